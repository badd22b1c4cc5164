# One entry point for people and CI. `make test` and `make demo` create the virtual environment.
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: install test test-fast lint demo bench clean

$(STAMP): pyproject.toml
	python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

install: $(STAMP)

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/hadolint docker/*.Dockerfile
	$(VENV)/bin/mypy

# The suite in two parts: the tests that keep to themselves on two pytest-xdist workers, with one
# torch/BLAS thread each (two workers of two spinning OpenMP threads each would oversubscribe the
# cores), then the `realtime` tests alone, whose deadlines must measure the code, not a neighbour.
# `make test MARKS='not browser'` selects within both parts; with MARKS a part may find no test
# (pytest's exit status 5), without, an empty part is a failure.
MARKS ?=
ALSO := $(if $(MARKS), and ($(MARKS)),)
MAY_BE_EMPTY := $(if $(MARKS),|| [ $$? -eq 5 ],)
test: $(STAMP)
	./scripts/ensure-chromium
	./scripts/ensure-r
	OMP_NUM_THREADS=1 $(PY) -m pytest -n 2 -m "not realtime$(ALSO)" $(PYTEST_ARGS) $(MAY_BE_EMPTY)
	$(PY) -m pytest -m "realtime$(ALSO)" $(PYTEST_ARGS) $(MAY_BE_EMPTY)

# The edit-and-check loop (under a minute on 2 cores, on two pytest-xdist workers): the domain
# logic and the service's API on SQLite; no browser, no PostgreSQL, no zenoh network of
# processes, no fuzzers, and not the import-boundary checks (a fresh interpreter per module:
# about 30 s of CPU). `make test` runs everything.
FAST_TESTS := tests/test_code_shape.py tests/questionnaires tests/policy_runtime/perception \
	tests/analysis/test_loading.py tests/analysis/test_stats.py \
	tests/policy_runtime/protocol/test_bounds.py tests/policy_runtime/protocol/test_zenoh_log.py \
	tests/policy_runtime/sim/test_physics.py tests/policy_runtime/sim/test_people.py \
	tests/policy_runtime/sim/test_sensors.py tests/policy_runtime/sim/test_metrics.py \
	tests/policy_runtime/node/test_safety.py tests/policy_runtime/node/test_config.py \
	tests/policy_runtime/training/test_dataset.py \
	tests/service/test_counterbalance.py tests/service/test_study_protocol.py \
	tests/service/test_text_rules.py tests/service/test_row_ids.py tests/service/test_robot_ids.py \
	tests/service/test_database.py tests/service/test_trials_and_responses.py \
	tests/service/test_deadline_and_after_answer.py tests/service/test_idempotency.py \
	tests/service/test_auth.py tests/service/test_accounts_sessions.py \
	tests/service/test_study_flow.py tests/service/test_privacy.py \
	tests/service/test_membership.py tests/service/test_audit_log.py
test-fast: $(STAMP)
	$(PY) -m pytest -q -n 2 -m "not slow and not browser and not postgres" $(FAST_TESTS) $(PYTEST_ARGS)

# `make demo PORT=8080` serves the demo on another port.
PORT ?= 8000
demo: $(STAMP)
	$(VENV)/bin/navstudy demo --port $(PORT)

bench: $(STAMP)
	for f in bench/bench_*.py; do echo "== $$f"; $(PY) $$f || exit 1; done

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache
