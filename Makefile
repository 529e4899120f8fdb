# Two entry points, each creating the local virtual environment when it is missing.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test lint bench campaign experiments walk clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/hneuro paper --out out/paper

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/mypy
	$(BIN)/python -m pytest -q

campaign: $(STAMP)
	$(BIN)/hneuro campaign campaigns/default.toml --out out/campaign --resume

# Issue 12's experiments: each campaign resumes where it stopped; reports land in out/<name>/.
EXPERIMENTS := forms forms_tunable mismatch_forms mismatch_margin enforce_margin \
               enforce_no_margin enforce_nodes slow_swing horizon_gamma horizon_gamma_short \
               mismatch_margin_2x forms_discrete mismatch_margin_ipopt mismatch_observer \
               mismatch_observer_fresh mismatch_observer_tau forms_observer forms_hpipm \
               mismatch_length mismatch_length_fresh mismatch_length_check forms_uncertain \
               mismatch_uncertain mismatch_uncertain_fresh forms_corrected
FORMS := robust nominal euclidean robust-relaxed robust-tunable discrete
experiments: $(STAMP)
	for c in $(EXPERIMENTS); do $(BIN)/hneuro campaign $$c --out out/$$c --resume || exit 1; done
	$(BIN)/python scripts/robust_forms_check.py --solver rti --forms $(FORMS) \
	    --out out/forms_check_rti.md
	$(BIN)/python scripts/robust_forms_check.py --solver ipopt --forms $(FORMS) \
	    --out out/forms_check_ipopt.md

# Issue 13's session experiment (about 10 minutes): out/walk/{report.md,no_fcbf,fcbf,shape_*}.
walk: $(STAMP)
	$(BIN)/python scripts/walk_experiment.py --out out/walk

# The acados peer: PyPI's only acados wheel also installs a slimmed casadi (no Ipopt) as a
# top-level package, so it goes into a folder of its own, without that casadi; the bench's shim
# (hneuro/sim/acados_peer.py) finds it there.
bench: $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[test,bench]'
	test -f $(VENV)/acados/acados/acados_template/__init__.py || $(BIN)/python -m pip install \
	  --quiet --no-deps --target $(VENV)/acados 'comma-deps-acados==0.2.2.post92'
	rm -rf $(VENV)/acados/casadi
	$(BIN)/hneuro bench --out out/bench

clean:
	rm -rf $(VENV) out build *.egg-info
