# LayerCode. A new user's two commands: `make demo` and `make test`.
VENV ?= .venv
PY := $(VENV)/bin/python
OUT ?= build

.PHONY: setup demo test bench cad cura-package clean

setup:
	@bash tools/bootstrap.sh

demo: setup
	$(PY) -m layercode demo --out $(OUT)/demo

test: setup
	$(PY) -m pytest -q tests

bench: setup
	$(PY) -m layercode bench

cad: setup
	$(PY) -m hardware_cad.build --out $(OUT)/cad

cura-package: setup
	$(PY) cura_plugin/build_package.py --out $(OUT)/cura

clean:
	rm -rf $(OUT) .pytest_cache
