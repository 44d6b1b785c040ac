# geomark: `make demo` runs the main job on data_samples/, `make test` the tests.
# Both set up the virtual environment (system library, packages) first.
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.geomark-installed
SAMPLE ?= data_samples/subject_000
OUT ?= out

.PHONY: demo test bench lint setup clean notebooks

$(STAMP): pyproject.toml scripts/setup.sh
	bash scripts/setup.sh $(VENV)
	touch $(STAMP)

setup: $(STAMP)

demo: $(STAMP)
	@mkdir -p $(OUT)
	$(VENV)/bin/geomark info $(SAMPLE).ply
	$(VENV)/bin/geomark estimate $(SAMPLE).ply --truth $(SAMPLE).lnd --table \
		--out $(OUT)/markers.json --plot $(OUT)/stages.png

test: $(STAMP)
	$(PY) -m pytest

bench: $(STAMP)
	@for f in benchmarks/bench_*.py; do echo "== $$f"; $(PY) $$f || exit 1; done

# notebooks/NN_*.py (jupytext py:percent) are the source; this writes the .ipynb beside them
notebooks: $(STAMP)
	$(VENV)/bin/jupytext --to ipynb notebooks/[0-9][0-9]_*.py

lint: $(STAMP)
	$(VENV)/bin/ruff check .

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache
