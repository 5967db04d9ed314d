# Two commands do all set-up on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3
VENV   ?= .venv
BIN     = $(VENV)/bin
STAMP   = $(VENV)/.installed-stamp
DEMO_OUT ?= demo-out

.PHONY: demo test bench lint venv clean browser warm pyc

venv: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[dev]'
	@$(MAKE) --no-print-directory browser
	@$(MAKE) --no-print-directory pyc
	@$(MAKE) --no-print-directory warm
	touch $(STAMP)

# the project's byte code, written even where PYTHONDONTWRITEBYTECODE is set (as on this project's CI machines):
# else every `sitl` and `gcs` process the suite starts compiles its ~70 modules from source again (~0.15 s each)
pyc:
	@$(BIN)/python -m compileall -q -j 0 autopilot sitl gcs_scripts logformat >/dev/null

# numba compiles the `--core numba` kernels once and caches them beside the sources (cache=True): five
# headless flights at set-up (the flight kernel with pid and with the compiled MPC, on ideal and on realistic
# sensing: its sensor and EKF kernels, and the per-period kernel for the steps it hands back; the random
# sinusoid's series; Dryden wind: the compiled step alone) so that neither the first `sitl fly --core numba`
# nor the suite pays the compile
warm:
	@echo "compiling the numba kernels (cached in the source tree)"
	@for args in "--controller pid --sensors ideal" "--controller pid-mpc --sensors ideal --param MPC_QP_SOLVER=1" \
	    "--controller pid" "--controller pid-mpc --param MPC_QP_SOLVER=1 --wind table3" \
	    "--controller pid --sensors ideal --wind dryden-light"; do \
	  $(BIN)/sitl fly missions/paper_table1.plan --core numba $$args --quiet >/dev/null || exit 1; done
	@# the kernels the flight inlines but the equality tests also call on their own (the mixer, the PID, the
	@# guidance sample, the sensors' and the EKF's steps, mpc_step, the wind's series over times): compiled here
	@# once, not in the suite
	@$(BIN)/python -m pytest -q -n 0 -p no:cacheprovider tests/test_flight_kernel.py tests/test_flight_kernel_sensing.py \
	    tests/test_mpc_compiled.py -k "mixer or pid_cascade or guidance_sample or sensor_step or ekf_step or mpc_step or covariance or wind_series" >/dev/null
	@# pytest's rewritten test modules (its assertion rewriting), cached in tests/__pycache__ as pip caches byte
	@# code at install: where PYTHONDONTWRITEBYTECODE is set (as on this project's CI machines) pytest never
	@# writes them, and every xdist worker rewrote all test modules again (collection 5.5 s, 2.2 s from the
	@# cache); pytest checks each against its source, so an edited test is rewritten as usual
	@PYTHONDONTWRITEBYTECODE= $(BIN)/python -m pytest -q -n 0 -p no:cacheprovider --collect-only >/dev/null

# Debian's chromium for tests/test_report_browser.py, installed with the rest of the set-up (as root, with
# apt-get, only when absent) so that `make test` does not spend its first half-minute in apt-get; the test's
# fixture still installs it, or fails, if this could not.
CHROMIUM ?= /usr/bin/chromium
browser:
	@if [ ! -x $(CHROMIUM) ] && command -v apt-get >/dev/null && [ "$$(id -u)" = 0 ]; then \
	  echo "installing Debian's chromium (for the report-page browser test)"; \
	  DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium >/dev/null 2>&1 || \
	  { apt-get update -q >/dev/null 2>&1 && DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium >/dev/null 2>&1; } || \
	  echo "could not install chromium; tests/test_report_browser.py will say so"; fi

demo: $(STAMP) pyc
	$(BIN)/python -m sitl.demo --out $(DEMO_OUT)

# one worker more than cores: the end-to-end tests spend part of their time waiting on sim-time pacing and on
# peers, and the extra worker fills it (measured side by side on 2 cores: -n 3 258 s, -n 2 298 s, 503 tests)
TEST_WORKERS ?= $(shell $(PYTHON) -c 'import os; print((os.cpu_count() or 1) + 1)')

test: $(STAMP) pyc
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS)

bench: $(STAMP) pyc
	@for b in benchmarks/bench_*.py; do echo "== $$b"; $(BIN)/python $$b || exit 1; done

lint: $(STAMP)
	$(BIN)/ruff check .

clean:
	rm -rf $(DEMO_OUT) runs .pytest_cache
