"""C11 / C22: discrete, strictly proper transfer functions; the stepper realises them exactly."""
from __future__ import annotations

import control
import numpy as np
import pytest

from gt_sim.controllers import C11_DESIGN, C22_DESIGN, PIDesign, PIStepper, c11, c22, pi_tf


@pytest.mark.parametrize("factory, design", [(c11, C11_DESIGN), (c22, C22_DESIGN)])
@pytest.mark.parametrize("dt", [0.1, 0.25])
def test_discrete_strictly_proper_with_integrator(factory, design, dt):
    tf = factory(dt)
    assert tf.dt == dt
    num = np.trim_zeros(np.asarray(tf.num[0][0], dtype=float), "f")
    den = np.asarray(tf.den[0][0], dtype=float)
    assert len(num) < len(den)              # strictly proper
    poles = np.sort(np.real(tf.poles()))
    np.testing.assert_allclose(poles, np.sort([1.0, np.exp(-dt / design.tf_s)]), atol=1e-12)
    # low-frequency behaviour of a PI: |C(e^{jw})| ~ Kp / (Ti w) as w -> 0
    w = 1e-4
    mag = abs(tf(np.exp(1j * w * dt)))
    assert mag == pytest.approx(abs(design.kp) / (design.ti_s * w), rel=1e-3)


@pytest.mark.parametrize("design", [C11_DESIGN, C22_DESIGN])
def test_stepper_equals_transfer_function(design):
    dt = 0.1
    rng = np.random.default_rng(0)
    e = rng.uniform(-1.0, 1.0, 300)
    st = PIStepper(design, dt)
    y = np.empty_like(e)
    for i, ei in enumerate(e):
        y[i] = st.output()
        st.update(float(ei))
    ref = control.forced_response(pi_tf(design, dt), T=np.arange(300) * dt, U=e).outputs
    np.testing.assert_allclose(y, ref, atol=1e-10)
    assert y[0] == 0.0                      # no direct feed-through


def test_c22_sign_opens_vanes_when_t5_too_hot():
    st = PIStepper(C22_DESIGN, 0.1)
    for _ in range(50):
        st.update(-5.0)                     # T5 above reference: error negative
    assert st.output() > 0.0                # VIGV open (angle up)


def test_bad_designs_refused():
    with pytest.raises(ValueError):
        PIDesign(kp=float("nan"), ti_s=1.0, tf_s=0.1)
    with pytest.raises(ValueError):
        PIDesign(kp=1.0, ti_s=-1.0, tf_s=0.1)
    with pytest.raises(ValueError):
        c11(0.0)
    with pytest.raises(ValueError):
        c22(float("inf"))
