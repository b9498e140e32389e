# quadfail developer/CI entry points. Everything runs through .venv/bin/...
# explicitly; nothing needs `source`.
#
#   make venv   create .venv and install the pinned environment (idempotent)
#   make lint   ruff and mypy on the whole tree (config: ruff.toml, mypy.ini)
#   make test   lint, then the test suite ($(TEST_CMD))
#   make demo   fly the nominal scenario through the ROS 2 graph, recorded, into bags/demo/
#   make clean  remove the venv and build outputs

PYTHON ?= python3.11
VENV   ?= .venv
VPY    := $(VENV)/bin/python
PIP    := $(VPY) -m pip --disable-pip-version-check
# PEP 660 editable installs need pip >= 21.3; older pips are upgraded, newer left alone.
PIP_MIN ?= 23.0
STAMP  := $(VENV)/.installed

TEST_CMD ?= $(VPY) -m pytest -q test
DEMO_CMD ?= $(VENV)/bin/quadfail fly demo --out bags/demo

.PHONY: all venv lint test demo clean constraints

all: test

venv: $(STAMP)

$(VENV)/pyvenv.cfg:
	$(PYTHON) -m venv $(VENV) || { rm -rf $(VENV); exit 1; }
	@# keep colcon from crawling the ROS packages inside the venv's share/
	touch $(VENV)/COLCON_IGNORE

# Reinstalls only when one of these files changes; a second `make` does nothing.
# */__init__.py: a new top-level package needs a reinstall of the editable finder.
$(STAMP): $(VENV)/pyvenv.cfg requirements.txt constraints.txt setup.py setup.cfg package.xml $(wildcard */__init__.py)
	@$(VPY) -c "import sys, pip; v = lambda s: tuple(int(x) for x in s.split('.')[:2]); sys.exit(v(pip.__version__) < v('$(PIP_MIN)'))" \
		|| $(PIP) install 'pip>=$(PIP_MIN)'
	$(PIP) install -r requirements.txt -c constraints.txt
	@# --use-pep517: a PEP 660 editable install, so the console scripts land in
	@# $(VENV)/bin (legacy `setup.py develop` would honour setup.cfg's lib/quadfail).
	$(PIP) install --no-deps --no-build-isolation --use-pep517 -c constraints.txt -e .
	touch $@

lint: venv
	$(VENV)/bin/ruff check .
	$(VENV)/bin/mypy

test: lint
	$(TEST_CMD)

demo: venv
	@# a demo talks to nothing beyond this machine
	rm -rf bags/demo
	ROS_AUTOMATIC_DISCOVERY_RANGE=$${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST} $(DEMO_CMD)

# Rewrite constraints.txt from the current venv (after deliberately changing deps).
constraints: venv
	{ sed -n '1,4p' constraints.txt; \
	  $(PIP) freeze --all --exclude-editable --exclude quadfail --exclude pip | sort -f; } > constraints.txt.new
	mv constraints.txt.new constraints.txt
	touch $(STAMP)

clean:
	rm -rf $(VENV) build install log .pytest_cache .mypy_cache .ruff_cache *.egg-info bags/demo
	find . -name __pycache__ -type d -prune -not -path './.git/*' -exec rm -rf {} +
