#!/usr/bin/env bash
# Proof by a client nobody here wrote: LinuxCNC's own hm2_eth driver talks to the
# simulated HostMot2 board (servolab-board-sim).
#
# Two network namespaces of this script's own, joined by a veth pair in
# 198.51.100.0/30 (TEST-NET-2): LinuxCNC (halrun) in one, the board sim in the other.
# Nothing is configured in the root namespace: hm2_eth's MAC read, its permanent ARP
# entry and its iptables rules all stay inside LinuxCNC's namespace. Both namespaces
# are deleted at the end and on any failure.
#
# Checks, each printed as PASS/FAIL with the log lines it rests on:
#   1. LinuxCNC reads the board's real MAC, identifies the board and registers it.
#   2. It takes the encoder, PWM generator and watchdog modules.
#   3. Under a commanded analog output the encoder counts move with the simulated
#      plant: no motion at 0 V; counting up with a positive velocity at +0.05 V; a
#      negative velocity after reversing to -0.1 V.
#   4. The watchdog bites when the servo thread stops: LinuxCNC kept it fed while the
#      thread ran (has_bit still FALSE, no bite in the board's log before the stop),
#      and the board bit within the pause after the stop.
#
# Requires root (network namespaces), iproute2, and linuxcnc-uspace
# (apt-get install -y linuxcnc-uspace). Exit status: 0 all checks passed, 1 a check
# failed or the environment made a step impossible (the log says which, and what was
# still shown), 2 missing prerequisites (nothing was run).
#
# Environment: INTEROP_LOG_DIR (default target/interop), BOARD_SIM (the
# servolab-board-sim binary; default: build it with cargo), SERVO_PERIOD_NS,
# WATCHDOG_NS, BOARD_EXTRA_ARGS (e.g. --trace).
set -uo pipefail

ROOT=$(cd "$(dirname "$0")/../.." && pwd)
LOG_DIR=${INTEROP_LOG_DIR:-$ROOT/target/interop}
NET_PREFIX=198.51.100.
HOST_IP=198.51.100.1
BOARD_IP=198.51.100.2
TAG=$$
NS_L=slcnc-$TAG
NS_B=slbrd-$TAG
IF_L=sll$TAG
IF_B=slb$TAG
BOARD_PID=
FIFO_DIR=
FAILED=0
PASSED=0

mkdir -p "$LOG_DIR"
SUMMARY=$LOG_DIR/summary.txt
: >"$SUMMARY"

say() { echo "interop: $*" | tee -a "$SUMMARY"; }
pass() { PASSED=$((PASSED + 1)); say "PASS $*"; }
fail() { FAILED=$((FAILED + 1)); say "FAIL $*"; }
evidence() { # file, pattern: the matching lines (at most 8) as evidence
    grep -E -- "$2" "$1" 2>/dev/null | head -n 8 | cut -c1-240 | sed 's/^/    | /' | tee -a "$SUMMARY"
}

cleanup() {
    if [[ -n $BOARD_PID ]] && kill -0 "$BOARD_PID" 2>/dev/null; then
        kill -TERM "$BOARD_PID" 2>/dev/null
        for _ in $(seq 50); do kill -0 "$BOARD_PID" 2>/dev/null || break; sleep 0.1; done
        kill -KILL "$BOARD_PID" 2>/dev/null
    fi
    # Deleting a namespace deletes the veth end inside it (and so its peer).
    ip netns del "$NS_L" 2>/dev/null
    ip netns del "$NS_B" 2>/dev/null
    [[ -n $FIFO_DIR ]] && rm -rf "$FIFO_DIR"
}
trap cleanup EXIT
trap 'exit 1' INT TERM

# --- prerequisites -----------------------------------------------------------------
if [[ $(id -u) -ne 0 ]]; then
    say "IMPOSSIBLE: network namespaces need root; nothing was run"
    exit 2
fi
for cmd in ip halrun halcmd; do
    if ! command -v "$cmd" >/dev/null; then
        say "IMPOSSIBLE: '$cmd' not found (install iproute2 and linuxcnc-uspace); nothing was run"
        exit 2
    fi
done
say "linuxcnc-uspace $(dpkg-query -W -f='${Version}' linuxcnc-uspace 2>/dev/null || echo '(version unknown)')"

# Never use an address range the machine already has.
if ip -4 addr | grep -q "inet ${NET_PREFIX}"; then
    say "IMPOSSIBLE: ${NET_PREFIX}0/24 is already in use on this machine; nothing was run:"
    ip -4 addr | grep "inet ${NET_PREFIX}" | tee -a "$SUMMARY"
    exit 2
fi

if [[ -z ${BOARD_SIM:-} ]]; then
    say "building servolab-board-sim"
    if ! (cd "$ROOT" && cargo build --release -q -p servolab-hm2-board) >"$LOG_DIR/build.log" 2>&1; then
        say "IMPOSSIBLE: the board sim does not build (see $LOG_DIR/build.log); nothing was run"
        exit 2
    fi
    BOARD_SIM=$ROOT/target/release/servolab-board-sim
fi

# --- namespaces --------------------------------------------------------------------
if ! {
    ip netns add "$NS_L" && ip netns add "$NS_B" &&
        # Created inside LinuxCNC's namespace, the peer directly in the board's: the
        # root namespace never holds either end.
        ip -n "$NS_L" link add "$IF_L" type veth peer name "$IF_B" netns "$NS_B" &&
        ip -n "$NS_L" addr add "$HOST_IP/30" dev "$IF_L" &&
        ip -n "$NS_B" addr add "$BOARD_IP/30" dev "$IF_B" &&
        ip -n "$NS_L" link set lo up && ip -n "$NS_B" link set lo up &&
        ip -n "$NS_L" link set "$IF_L" up && ip -n "$NS_B" link set "$IF_B" up
} 2>"$LOG_DIR/netns.log"; then
    say "IMPOSSIBLE: could not set up the network namespaces:"
    sed 's/^/    | /' "$LOG_DIR/netns.log" | tee -a "$SUMMARY"
    exit 1
fi
BOARD_MAC=$(ip netns exec "$NS_B" cat "/sys/class/net/$IF_B/address")
say "namespaces $NS_L ($HOST_IP) and $NS_B ($BOARD_IP on $IF_B, MAC $BOARD_MAC) joined by a veth pair"

# --- the board -----------------------------------------------------------------------
# shellcheck disable=SC2086
ip netns exec "$NS_B" "$BOARD_SIM" --bind "$BOARD_IP:27181" --clock free --plant motor \
    --period-us 500 --verbose ${BOARD_EXTRA_ARGS:-} >"$LOG_DIR/board.log" 2>&1 &
BOARD_PID=$!
for _ in $(seq 100); do
    grep -q "listening on" "$LOG_DIR/board.log" && break
    kill -0 "$BOARD_PID" 2>/dev/null || break
    sleep 0.1
done
if ! grep -q "listening on" "$LOG_DIR/board.log"; then
    say "IMPOSSIBLE: the board sim did not start:"
    sed 's/^/    | /' "$LOG_DIR/board.log" | tee -a "$SUMMARY"
    exit 1
fi
evidence "$LOG_DIR/board.log" "listening on"

# --- LinuxCNC -------------------------------------------------------------------------
# halrun as root needs an unprivileged RTAPI_UID and an RTAPI_FIFO_PATH (the master's
# socket file) in a directory that uid can write.
FIFO_DIR=$(mktemp -d /tmp/servolab-rtapi.XXXXXX)
NOBODY_UID=$(id -u nobody)
chown "$NOBODY_UID" "$FIFO_DIR"
export RTAPI_UID=$NOBODY_UID
export RTAPI_FIFO_PATH=$FIFO_DIR/rtapi.sock

# This sandbox is not realtime (rtapi reports "POSIX non-realtime"). With a 1 ms thread
# and hm2_eth's default read timeout (80 % of the period), replies that waited up to
# ~0.8 ms for a CPU timed out now and then, and after a few hm2_eth gave up with
# "error finishing read". A 2 ms thread and a 100 ms watchdog keep scheduling noise
# out of the verdict; the protocol exchanged is the same. (A 20 ms watchdog bit once
# in CI while the thread was running: the host left LinuxCNC's thread unscheduled for
# longer than that. The board's log says how long the host was silent before each
# bite.) The pause after the stop (1 s) is ten watchdog periods.
SERVO_PERIOD_NS=${SERVO_PERIOD_NS:-2000000}
WATCHDOG_NS=${WATCHDOG_NS:-100000000}
B=hm2_7i97.0
HAL=$LOG_DIR/interop.hal
SAMPLES=$LOG_DIR/samples
rm -rf "$SAMPLES"
mkdir -p "$SAMPLES"
chmod 777 "$SAMPLES"
# sample.sh NAME [PIN]: PIN's value (halcmd getp), or the wall-clock epoch without a
# PIN, into $SAMPLES/NAME. (halcmd passes loadusr arguments verbatim, quotes
# included, so the redirections live in this script.)
SAMPLE=$LOG_DIR/sample.sh
{
    echo '#!/bin/sh'
    echo "if [ -n \"\$2\" ]; then halcmd getp \"\$2\" >\"$SAMPLES/\$1\" 2>&1; else date +%s.%N >\"$SAMPLES/\$1\"; fi"
} >"$SAMPLE"
chmod 755 "$SAMPLE"

cat >"$HAL" <<HAL
loadrt hostmot2 debug_modules=1
loadrt hm2_eth board_ip=$BOARD_IP debug=1
loadrt threads name1=servo-thread period1=$SERVO_PERIOD_NS
addf $B.read servo-thread
addf $B.write servo-thread
# The 7I97's analog outputs: PWM in offset form, value in volts (+-10 V full scale).
setp $B.pwmgen.00.output-type 1
setp $B.pwmgen.00.offset-mode 1
setp $B.pwmgen.00.scale 10
setp $B.pwmgen.00.value 0
setp $B.pwmgen.00.enable 1
setp $B.encoder.00.scale 10000
setp $B.watchdog.timeout_ns $WATCHDOG_NS
show pin $B.encoder.00.rawcounts
show pin $B.pwmgen.00.value
start
loadusr -w sleep 0.5
loadusr -w $SAMPLE rest.counts $B.encoder.00.rawcounts
loadusr -w $SAMPLE rest.velocity $B.encoder.00.velocity
setp $B.pwmgen.00.value 0.05
loadusr -w sleep 1.0
loadusr -w $SAMPLE forward.counts $B.encoder.00.rawcounts
loadusr -w $SAMPLE forward.velocity $B.encoder.00.velocity
setp $B.pwmgen.00.value -0.1
loadusr -w sleep 2.0
loadusr -w $SAMPLE reverse.counts $B.encoder.00.rawcounts
loadusr -w $SAMPLE reverse.velocity $B.encoder.00.velocity
loadusr -w $SAMPLE running.has_bit $B.watchdog.has_bit
loadusr -w $SAMPLE stop.epoch
stop
loadusr -w sleep 1.0
loadusr -w $SAMPLE restart.epoch
start
loadusr -w sleep 0.3
loadusr -w $SAMPLE restarted.has_bit $B.watchdog.has_bit
stop
HAL
say "running halrun -f $HAL in $NS_L (RTAPI_UID=$RTAPI_UID, servo thread $SERVO_PERIOD_NS ns)"
timeout 60 ip netns exec "$NS_L" halrun -f "$HAL" >"$LOG_DIR/halrun.log" 2>&1
HALRC=$?
say "halrun exited with $HALRC (full log: $LOG_DIR/halrun.log)"
if [[ $HALRC -eq 124 ]]; then
    say "halrun did not finish within 60 s; the checks below use what it logged"
fi

HLOG=$LOG_DIR/halrun.log
BLOG=$LOG_DIR/board.log
sample() { tr -d ' \n' <"$SAMPLES/$1" 2>/dev/null; }

# 1. identification
if grep -q "Hardware address (MAC): ${BOARD_MAC}" "$HLOG" && grep -q "discovered 7I97" "$HLOG" \
    && grep -Eq "hm2/$B: registered" "$HLOG"; then
    pass "LinuxCNC read the board's MAC, identified a 7I97 and registered it"
else
    fail "LinuxCNC did not identify and register the board"
fi
evidence "$HLOG" "Hardware address|discovered|Low Level init|registered|fails HM2 registration|ERROR|error"

# 2. modules (hostmot2 debug_modules=1 lists the modules it uses)
if grep -Eq "$B: Encoders: 6" "$HLOG" && grep -Eq "$B: PWMGen: 6" "$HLOG" \
    && grep -Eq "$B: Watchdog: 1" "$HLOG" && grep -q "$B.encoder.00.rawcounts" "$HLOG"; then
    pass "LinuxCNC took the encoder, PWM generator and watchdog modules"
else
    fail "LinuxCNC did not take the encoder, PWM generator and watchdog modules"
fi
evidence "$HLOG" ": Encoders: |: PWMGen: |: Watchdog: |counter_addr|pwm_value_addr|timer_addr"

# 3. counts follow the plant under the commanded output
R0=$(sample rest.counts)
V0=$(sample rest.velocity)
R1=$(sample forward.counts)
V1=$(sample forward.velocity)
R2=$(sample reverse.counts)
V2=$(sample reverse.velocity)
say "encoder.00 (counts, rev/s): 0 V for 0.5 s: $R0, $V0; then +0.05 V for 1 s: $R1, $V1; then -0.1 V for 2 s: $R2, $V2"
if [[ $R0 =~ ^-?[0-9]+$ && $R1 =~ ^-?[0-9]+$ && $R2 =~ ^-?[0-9]+$ ]] \
    && (( R0 == 0 && R1 > 1000 )) \
    && awk -v v0="$V0" -v a="$V1" -v b="$V2" 'BEGIN { exit !(v0 == 0 && a > 0.1 && b < -0.1) }'; then
    pass "encoder counts move with the simulated plant under the commanded output (rest, forward, reverse)"
else
    fail "encoder counts did not follow the commanded output as expected"
fi

# 4. watchdog bite when the thread stops
HB_RUN=$(sample running.has_bit)
HB_AFTER=$(sample restarted.has_bit)
T_STOP=$(sample stop.epoch)
T_RESTART=$(sample restart.epoch)
FIRST_BITE=$(sed -n 's/.*watchdog bit at .*(epoch \([0-9.]*\)).*/\1/p' "$BLOG" | head -n 1)
say "watchdog.has_bit at the end of the run: $HB_RUN; thread stopped at epoch $T_STOP, restarted at $T_RESTART; first bite at epoch ${FIRST_BITE:-none}; has_bit after the restart: $HB_AFTER"
if [[ $HB_RUN == FALSE && -n $FIRST_BITE && -n $T_STOP && -n $T_RESTART ]] \
    && awk -v b="$FIRST_BITE" -v s="$T_STOP" -v r="$T_RESTART" 'BEGIN { exit !(b > s && b < r) }'; then
    pass "the watchdog bit after the servo thread stopped, within the pause, and not before"
else
    fail "the watchdog did not bite (only) after the servo thread stopped"
fi
evidence "$BLOG" "watchdog bit"
if grep -q "Watchdog has bit" "$HLOG"; then
    say "LinuxCNC itself reported the bite when its thread ran again:"
    evidence "$HLOG" "Watchdog has bit"
else
    say "note: LinuxCNC did not report the bite after the restart (its packet-error recovery rewrote the watchdog status register before reading it); the board log above is the evidence"
fi

# The board's counters: every datagram accounted for.
kill -TERM "$BOARD_PID" 2>/dev/null
for _ in $(seq 50); do kill -0 "$BOARD_PID" 2>/dev/null || break; sleep 0.1; done
wait "$BOARD_PID" 2>/dev/null
say "board sim exited with $? on SIGTERM"
BOARD_PID=
evidence "$BLOG" "^stopped:|rejected \("

say "$PASSED passed, $FAILED failed (logs in $LOG_DIR)"
[[ $FAILED -eq 0 && $PASSED -eq 4 ]]
