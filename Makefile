# Convoy — two set-up commands: `make run` and `make test` (see README.md).
# Everything builds in the `release` profile only, so the OpenCV bindings compile once.

SHELL := /bin/bash
.DEFAULT_GOAL := run
CARGO ?= cargo
# Debian packages the build and the tests need; installed only when absent.
APT_PACKAGES := curl pkg-config clang libclang-dev libopencv-dev libopencv-contrib-dev \
                fonts-dejavu-core chromium \
                gcc-avr avr-libc arduino-core-avr arduino-mk simavr libsimavr-dev
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)
BIN := target/release/convoy

.PHONY: run test deps build web firmware lint bench clean

# The dashboard's API types are generated from the OpenAPI spec during its build (not
# committed), so the spec is a source of the dashboard too.
WEB_SRC := $(shell find web/src web/index.html web/vite.config.ts web/tsconfig.json web/package.json \
             web/tools/openapi-types/package.json -type f -not -path 'web/src/generated/*' 2>/dev/null) \
           api-spec/openapi.yaml

## Install what is missing (apt packages only when absent).
deps:
	@missing=""; for p in $(APT_PACKAGES); do \
	  dpkg-query -W -f='$${Status}' $$p 2>/dev/null | grep -q "ok installed" || missing="$$missing $$p"; \
	done; \
	if [ -n "$$missing" ]; then \
	  echo "installing:$$missing"; \
	  $(SUDO) apt-get update -qq && DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq $$missing; \
	fi

## Build the server (release profile).
build: deps
	$(CARGO) build --release --bin convoy

## The dashboard (TypeScript + Vite), rebuilt only when its sources change.
web/node_modules/.package-lock.json: web/package-lock.json
	cd web && npm ci --no-audit --no-fund
web/dist/index.html: web/node_modules/.package-lock.json $(WEB_SRC)
	cd web && npm run build
web: deps web/dist/index.html

## The robot firmware (ATmega328P, prints its flash and RAM use) and its simavr harness.
firmware: deps
	$(MAKE) --no-print-directory -C firmware

## Start the embedded simulated warehouse and print the dashboard URL.
run: build web
	$(BIN) serve $(ARGS)

## Run every test: the firmware build, Rust unit + integration tests (the firmware in the
## loop among them), schemathesis against the OpenAPI spec, then the dashboard in headless
## Chromium.
test: build web firmware
	$(CARGO) test --release --workspace
	tests/schemathesis/run.sh
	cd web && npm test

## fmt + clippy (same profile as the tests).
lint:
	$(CARGO) fmt --all -- --check
	$(CARGO) clippy --release --workspace --all-targets -- -D warnings

## Criterion benchmarks (planner vs pathfinding, control tick, vision).
bench: deps
	$(CARGO) bench -p convoy -- --noplot

clean:
	$(CARGO) clean
