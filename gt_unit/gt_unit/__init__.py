"""One unit as gt knows it (no ROS): ``profile`` (the unit profile and its validation), ``units`` (signal
units and their conversion to gt's canonical ones), ``topics`` (what a live node reads from gt's
messages, by the profile) and ``files`` (the small configured files -- certificates, keys, password files --
read whole or refused with the reason)."""
