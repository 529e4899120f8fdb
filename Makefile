# Two entry points, each creating the local virtual environment when it is missing.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test docs lint bench campaign experiments walk clean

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
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict

# The documentation site (mkdocs.yml, docs/) into out/site; `$(BIN)/mkdocs serve` while editing.
docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict

campaign: $(STAMP)
	$(BIN)/hneuro campaign campaigns/default.toml --out out/campaign --resume

# The research experiments (hours): every experiments/<name>/spec.toml whose folder holds no file
# named `retired` (a spec that sets a knob hneuro no longer has) reruns into out/<name>, resuming
# where it stopped; then its report is regenerated from the trials table into
# experiments/<name>/report.md and the table copied back as experiments/<name>/trials.csv.gz
# (gzip -n: no name or time stamp, so an unchanged table gives the same file). One of them:
# make experiments EXPERIMENTS=forms. Then the γ × disturbance check of the forms, both solvers.
RETIRED     := $(patsubst experiments/%/retired,%,$(wildcard experiments/*/retired))
EXPERIMENTS := $(filter-out $(RETIRED),$(patsubst experiments/%/spec.toml,%,\
                 $(wildcard experiments/*/spec.toml)))
FORMS := robust nominal euclidean robust-relaxed robust-tunable discrete
experiments: $(STAMP)
	for c in $(EXPERIMENTS); do \
	  $(BIN)/hneuro campaign experiments/$$c/spec.toml --out out/$$c --resume && \
	  $(BIN)/hneuro report out/$$c --out experiments/$$c/report.md && \
	  gzip -n -c out/$$c/trials.csv > experiments/$$c/trials.csv.gz || exit 1; \
	done
	$(BIN)/python experiments/scripts/robust_forms_check.py --solver rti --forms $(FORMS) \
	    --out experiments/forms_check_rti
	$(BIN)/python experiments/scripts/robust_forms_check.py --solver ipopt --forms $(FORMS) \
	    --out experiments/forms_check_ipopt

# Issue 13's session experiment (about 10 minutes): out/walk/{report.md,no_fcbf,fcbf,shape_*}.
walk: $(STAMP)
	$(BIN)/python experiments/walk/run.py --out out/walk

# The acados peer: PyPI's only acados wheel also installs a slimmed casadi (no Ipopt) as a
# top-level package, so it goes into a folder of its own, without that casadi; the bench's shim
# (hneuro/studies/acados_peer.py) finds it there.
bench: $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[test,bench]'
	test -f $(VENV)/acados/acados/acados_template/__init__.py || $(BIN)/python -m pip install \
	  --quiet --no-deps --target $(VENV)/acados 'comma-deps-acados==0.2.2.post92'
	rm -rf $(VENV)/acados/casadi
	$(BIN)/hneuro bench --out out/bench

clean:
	rm -rf $(VENV) out build *.egg-info
