#!/usr/bin/env bash
# Regenerates the benchmark report, docs/benchmarks.md and docs/figures/bench-*.svg, on this
# machine: builds the release binary, runs every benchmark of the project and writes the
# report from their results (every number and every number-dependent sentence in it comes
# from this run). About 5–8 minutes on a 2-vCPU machine.
#
#   benches/report.sh
#
# Needs a Rust toolchain. Uses, where installed (and says so where not): cyclictest
# (Debian/Ubuntu: apt-get install -y rt-tests), perf, valgrind and strace. Run it as root, or
# with an rtprio limit (ulimit -r), for SCHED_FIFO; on a quiet machine for stable tails.
# Results stay in $RESULTS (default $CARGO_TARGET_DIR/bench-report) for a closer look.
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$PWD/target}"
RESULTS="${RESULTS:-$CARGO_TARGET_DIR/bench-report}"
rm -rf "$RESULTS"
mkdir -p "$RESULTS"
started=$(date +%s)
step() { echo; echo "== $* ($(($(date +%s) - started)) s)"; }

step "build (release)"
cargo build --release --quiet -p cohort --bin cohort
cargo build --release --quiet -p cohort-tools --bin cohort-tools
BIN="$CARGO_TARGET_DIR/release/cohort"
TOOLS="$CARGO_TARGET_DIR/release/cohort-tools"

step "machine"
{
    echo "date: $(date -u '+%Y-%m-%d %H:%M UTC')"
    echo "cpu: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2- | sed 's/^ *//')"
    echo "vcpus: $(nproc)"
    echo "kernel: $(uname -sr)"
    if grep -qw hypervisor /proc/cpuinfo; then
        echo "virtualisation: virtual machine (hypervisor flag set; systemd-detect-virt: $(systemd-detect-virt 2>/dev/null || echo n/a))"
    else
        echo "virtualisation: none detected"
    fi
    echo "load average at start: $(cut -d' ' -f1-3 /proc/loadavg) (other work on the machine while it ran)"
    if command -v cyclictest >/dev/null; then
        echo "cyclictest: $(cyclictest --help 2>&1 | head -1)"
    else
        echo "cyclictest: not installed"
    fi
    echo "rustc: $(rustc --version)"
} | tee "$RESULTS/machine.txt"
command -v cyclictest >/dev/null || echo "cyclictest is not installed (Debian/Ubuntu: apt-get install -y rt-tests): the jitter bench measures our side only"

step "scheduler wake-up against cyclictest (bench jitter)"
"$BIN" bench jitter --seconds 10 --out "$RESULTS/jitter" | tee "$RESULTS/jitter.txt"

step "one IPC hop, one per ms (bench ipc)"
"$BIN" bench ipc --samples 5000 --interval-us 1000 --out "$RESULTS/ipc-paced" | tee "$RESULTS/ipc-paced.txt"

step "one IPC hop, back to back (bench ipc)"
"$BIN" bench ipc --samples 20000 --interval-us 0 --out "$RESULTS/ipc-b2b" | tee "$RESULTS/ipc-b2b.txt"

step "the full tick per agent count (bench chain)"
"$BIN" bench chain --seconds 3 --out "$RESULTS/chain" | tee "$RESULTS/chain.txt"

step "the hold policy at work, cyclictest beside it (bench hold)"
"$BIN" bench hold scenarios/s05_two_wmm_bar.toml --duration 30 --out "$RESULTS/hold-s05" | tee "$RESULTS/hold-s05.txt"
"$BIN" bench hold scenarios/s11_agent_failure.toml --duration 20 --out "$RESULTS/hold-s11" | tee "$RESULTS/hold-s11.txt"

step "lock-step profile (cohort-tools profile)"
"$TOOLS" profile --cohort "$BIN" --seconds 2 --repeats 3 --out "$RESULTS/profile" | tee "$RESULTS/profile.txt"

step "plant step (criterion, short settings)"
rm -rf "$CARGO_TARGET_DIR/criterion/plant_step" "$CARGO_TARGET_DIR/criterion/free_wmm_step"
cargo bench --quiet --bench plant_step -- --warm-up-time 0.5 --measurement-time 1 --noplot 2>&1 | tee "$RESULTS/plant_step.txt"

step "controller step"
cargo bench --quiet --bench controller_step 2>&1 | tee "$RESULTS/controller_step.txt"

step "report"
"$TOOLS" report --results "$RESULTS" --criterion "$CARGO_TARGET_DIR/criterion" --out docs/benchmarks.md --figures docs/figures --command benches/report.sh
echo "done in $(($(date +%s) - started)) s"
