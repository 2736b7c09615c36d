# gt — the two commands users need are `make demo` and `make test`; both bootstrap first.
SHELL := /bin/bash
ENV := source ros2_ws/env.sh
NAME ?=
PYTEST_ARGS ?=
DEMO_ARGS ?=
TEST_WORKERS ?= 2

.PHONY: bootstrap demo test bench lint docs-figures clean

bootstrap:
	@bash ros2_ws/bootstrap.sh

demo: bootstrap
	@$(ENV) && python ros2_ws/tools/demo.py $(DEMO_ARGS)

# Two tiers at once, $(PYTEST_ARGS) passed to both: the ROS integration tests (tests/integration: graphs,
# marked `integration` by tests/conftest.py) one at a time, and beside them, at a lower CPU priority (nice), the
# unit tests on $(TEST_WORKERS) pytest-xdist workers (each takes whole files, so module fixtures are built once).
# The graphs spend most of their time waiting for one another (lockstep handshakes, real-time rates, start-ups),
# which is the CPU the unit tier gets; nice keeps it from slowing them. The unit tier's report follows the
# integration tier's; stopping make (Ctrl-C, SIGTERM) stops both (the unit tier is a process group of its own,
# stopped with its xdist workers). Both always run; the target fails if either failed. pytest's exit 5 (no test
# selected) of one tier is no failure, e.g. PYTEST_ARGS="-k" matching one tier only.
test: bootstrap
	@$(ENV) && unit_log=$$(mktemp) && \
	{ setsid nice -n 15 python -m pytest -n $(TEST_WORKERS) --dist loadfile -m "not integration" tests $(PYTEST_ARGS) \
	  >"$$unit_log" 2>&1 & unit_pid=$$!; } && \
	trap 'kill -TERM -- -$$unit_pid 2>/dev/null; wait $$unit_pid; rm -f "$$unit_log"; exit 130' INT TERM && \
	python -m pytest -m integration tests $(PYTEST_ARGS); integ=$$?; \
	wait $$unit_pid; unit=$$?; echo "== unit tier"; cat "$$unit_log"; rm -f "$$unit_log"; \
	if [ $$unit = 5 ] && [ $$integ = 5 ]; then exit 5; fi; \
	for rc in $$unit $$integ; do if [ $$rc != 0 ] && [ $$rc != 5 ]; then exit $$rc; fi; done

bench: bootstrap
	@$(ENV) && if [ -n "$(NAME)" ]; then \
	  python tests/bench/bench_$(NAME).py; \
	else \
	  rc=0; for b in tests/bench/bench_*.py; do echo "== $$b"; python "$$b" || rc=1; done; exit $$rc; \
	fi

docs-figures: bootstrap
	@$(ENV) && python ros2_ws/tools/hammerstein_figures.py --docs
	@$(ENV) && python ros2_ws/tools/prognosis_figure.py --docs

lint: bootstrap
	@$(ENV) && ruff check gt_ros gt_unit gt_sim gt_ident gt_control gt_plant gt_bringup tests ros2_ws/tools && python ros2_ws/tools/check_core_imports.py

clean:
	rm -rf ros2_ws/build ros2_ws/install ros2_ws/log ros2_ws/log-build.txt
