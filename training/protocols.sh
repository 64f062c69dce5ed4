#!/usr/bin/env bash
# The evaluation protocols of docs/evaluation.md and the shipped models, one command each:
#   bash training/protocols.sh data      # generate the data sets (data/...)
#   bash training/protocols.sh a|b|c|d|e|f
#   bash training/protocols.sh models    # models/hexa-x-rpm.onnx, hexa-x-pwm.onnx, hexa-x-pwm-inflight.onnx
#   bash training/protocols.sh explore   # the longer and wider runs that were not shipped
#   bash training/protocols.sh chunks    # training in chunks against window by window (session 6)
#   bash training/protocols.sh xl        # the chunked members on 1.9x the training flights (session 7)
#   bash training/protocols.sh edges     # the padded network's edge outputs; it, trained in chunks (session 7)
#   bash training/protocols.sh pwm-chunks # the motor-output network trained in chunks (session 8)
#   bash training/protocols.sh pwm-inflight # the motor-output model for after the in-flight baseline (session 9)
#   bash training/protocols.sh pwm-inflight-xl # the same on 1.9x and 3.6x the training flights (session 10; shipped)
#   bash training/protocols.sh real      # the method check on real flights (CrazyPAD, ../shared)
#   bash training/protocols.sh quad      # models/quad-x-pwm.onnx, quad-x-pwm-inflight.onnx (realistic simulator)
#   bash training/protocols.sh realflights # docs/real-flights.md, the real vehicles (../shared)
#   bash training/protocols.sh all
# Outputs: data/ (logs), runs/ (checkpoints), reports/ (metrics.json, report.md, plots).
# Sizes are the CPU budget of this project (2 cores): SCALE=2 doubles every data set.
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${BIN:-.venv/bin}
SCALE=${SCALE:-1}
JOBS=${JOBS:-2}
n() { echo $(( $1 * SCALE )); }
GEN="$BIN/fdi-sitl generate --jobs $JOBS --no-progress"
MIX="--duration 60 --mission mix"
FIT="$BIN/fdi-train fit --no-progress"
# Without the in-flight baseline (the figures of sessions 1-8; the daemon's default learns one for
# a motor-output model since session 9): the commands that score with it say --in-flight-baseline
# auto or on (the last flag wins).
EVAL="$BIN/fdi-train evaluate --in-flight-baseline off"
merge() { "$BIN/python" -m training.protocols merge "$@"; }
gen() { local out=$1; shift; [ -f "$out/manifest.json" ] || $GEN --out "$out" "$@"; }

data_main() {  # one airframe, continuous severities 0-20 %, mid-flight onsets, wind up to moderate
  gen data/parts/main-calm $MIX --flights "$(n 50)" --seed 101 --faults single --onset random --wind calm
  gen data/parts/main-light $MIX --flights "$(n 50)" --seed 102 --faults single --onset random --wind light
  gen data/parts/main-moderate $MIX --flights "$(n 40)" --seed 103 --faults single --onset random --wind moderate
  gen data/parts/main2-calm $MIX --flights "$(n 110)" --seed 111 --faults single --onset random --wind calm
  gen data/parts/main2-light $MIX --flights "$(n 110)" --seed 112 --faults single --onset random --wind light
  gen data/parts/main2-moderate $MIX --flights "$(n 110)" --seed 113 --faults single --onset random --wind moderate
  gen data/parts/healthy-calm $MIX --flights "$(n 10)" --seed 104 --faults none --wind calm
  gen data/parts/healthy-light $MIX --flights "$(n 10)" --seed 105 --faults none --wind light
  gen data/parts/healthy-moderate $MIX --flights "$(n 10)" --seed 106 --faults none --wind moderate
  gen data/parts/healthy2-mix $MIX --flights "$(n 30)" --seed 114 --faults none --wind light
  [ -f data/main/manifest.json ] || merge data/main data/parts/main-{calm,light,moderate} \
    data/parts/main2-{calm,light,moderate} data/parts/healthy-{calm,light,moderate} data/parts/healthy2-mix
}
data_wide() {  # data/main plus training-only flights with severities up to 28 % (config train_only:
  # the tested range 0-20 % then ends inside the training distribution, not on its edge)
  data_main
  gen data/parts/wide-calm $MIX --flights "$(n 70)" --seed 121 --faults single --onset random --wind calm --max-severity 0.28
  gen data/parts/wide-light $MIX --flights "$(n 70)" --seed 122 --faults single --onset random --wind light --max-severity 0.28
  gen data/parts/wide-moderate $MIX --flights "$(n 70)" --seed 123 --faults single --onset random --wind moderate --max-severity 0.28
  [ -f data/main-wide/manifest.json ] || merge data/main-wide data/parts/main-{calm,light,moderate} \
    data/parts/main2-{calm,light,moderate} data/parts/healthy-{calm,light,moderate} data/parts/healthy2-mix \
    data/parts/wide-{calm,light,moderate}
}
data_valc() {  # session 9: 100 validation flights of random waypoint missions only (data/main's
  # other kinds hover early and learn the in-flight baseline at once; these learn it slowly, so a
  # fault often comes first: the rule for that case was chosen here), never trained on
  local r="--duration 60 --mission random"
  gen data/parts/valc-calm $r --flights "$(n 30)" --seed 151 --faults single --onset random --wind calm
  gen data/parts/valc-light $r --flights "$(n 30)" --seed 152 --faults single --onset random --wind light
  gen data/parts/valc-moderate $r --flights "$(n 30)" --seed 153 --faults single --onset random --wind moderate
  gen data/parts/valc-healthy $r --flights "$(n 10)" --seed 154 --faults none --wind light
  [ -f data/valc/manifest.json ] || merge data/valc data/parts/valc-{calm,light,moderate,healthy}; }
data_valb() {  # session 7: 100 more validation flights of data/main's kind (never trained on), to
  # choose between two RPM candidates that the 80 validation flights of the split left level
  gen data/parts/valb-calm $MIX --flights "$(n 30)" --seed 141 --faults single --onset random --wind calm
  gen data/parts/valb-light $MIX --flights "$(n 30)" --seed 142 --faults single --onset random --wind light
  gen data/parts/valb-moderate $MIX --flights "$(n 30)" --seed 143 --faults single --onset random --wind moderate
  gen data/parts/valb-healthy $MIX --flights "$(n 10)" --seed 144 --faults none --wind light
  [ -f data/valb/manifest.json ] || merge data/valb data/parts/valb-{calm,light,moderate,healthy}
}
data_xl() {  # data/main-wide plus 480 training-only flights (prefix "xl-", config train_only;
  # session 7): 450 with one rotor damaged 1-20 % from a random onset, 30 healthy; the split's
  # validation and test flights stay those of data/main-wide
  data_wide
  gen data/parts/xl-calm $MIX --flights "$(n 150)" --seed 131 --faults single --onset random --wind calm
  gen data/parts/xl-light $MIX --flights "$(n 150)" --seed 132 --faults single --onset random --wind light
  gen data/parts/xl-moderate $MIX --flights "$(n 150)" --seed 133 --faults single --onset random --wind moderate
  gen data/parts/xl-healthy $MIX --flights "$(n 30)" --seed 134 --faults none --wind light
  [ -f data/main-xl/manifest.json ] || merge data/main-xl data/parts/main-{calm,light,moderate} \
    data/parts/main2-{calm,light,moderate} data/parts/healthy-{calm,light,moderate} data/parts/healthy2-mix \
    data/parts/wide-{calm,light,moderate} data/parts/xl-{calm,light,moderate,healthy}
}

data_xxl() {  # data/main-xl plus 960 more training-only flights of data/main's kind (prefix
  # "xxl-"; session 10: the model for after the in-flight baseline gained from each doubling of its
  # training flights); the split's validation and test flights stay those of data/main-wide
  data_xl
  local p
  for p in "calm 161 165" "light 162 166" "moderate 163 167"; do set -- $p
    gen "data/parts/xxl-$1" $MIX --flights "$(n 150)" --seed "$2" --faults single --onset random --wind "$1"
    gen "data/parts/xxl-${1}2" $MIX --flights "$(n 150)" --seed "$3" --faults single --onset random --wind "$1"
  done
  gen data/parts/xxl-healthy $MIX --flights "$(n 30)" --seed 164 --faults none --wind light
  gen data/parts/xxl-healthy2 $MIX --flights "$(n 30)" --seed 168 --faults none --wind light
  [ -f data/main-xxl/manifest.json ] || merge data/main-xxl data/parts/main-{calm,light,moderate} \
    data/parts/main2-{calm,light,moderate} data/parts/healthy-{calm,light,moderate} data/parts/healthy2-mix \
    data/parts/wide-{calm,light,moderate} data/parts/xl-{calm,light,moderate,healthy} \
    data/parts/xxl-{calm,light,moderate,healthy} data/parts/xxl-{calm,light,moderate,healthy}2
}

fit_eval() {  # NAME DATA CONFIG [TEST_DATA] [evaluate args...]
  local name=$1 data=$2 cfg=$3 test=${4:-$2}; shift 4 || shift $#
  [ -f "runs/$name/baseline.json" ] || $FIT --data "$data" --out "runs/$name" --config "$cfg"
  "$BIN/fdi-train" export "runs/$name" --out "runs/$name/model.onnx" --name "$name"
  $EVAL --model "runs/$name/model.onnx" --data "$test" --out "reports/$name" \
    --baseline "runs/$name/baseline.json" "$@"
}

data_c() { gen data/paper-sim --preset paper-sim --seed 301
  # five times the flights (does more data make damage on every rotor learnable?)
  gen data/parts/paper-sim-2 --preset paper-sim --seed 302 --flights "$(n 800)"
  [ -f data/paper-sim-big/manifest.json ] || merge data/paper-sim-big data/paper-sim data/parts/paper-sim-2; }
data_d() {  # train on the paper's five levels, test on unseen ones (between and beyond)
  gen data/parts/sev-train $MIX --flights "$(n 100)" --seed 401 --faults single --onset random --wind light --severities 0,0.05,0.1,0.15,0.2
  gen data/parts/sev-test $MIX --flights "$(n 40)" --seed 402 --faults single --onset random --wind light --severities 0.075,0.125,0.25,0.3 --max-severity 0.3
}
data_e() {  # train calm + light, test moderate + strong
  data_main
  [ -f data/wind-train/manifest.json ] || merge data/wind-train data/parts/main-{calm,light} \
    data/parts/main2-{calm,light} data/parts/healthy-{calm,light} data/parts/healthy2-mix
  gen data/parts/wind-moderate $MIX --flights "$(n 15)" --seed 501 --faults single --onset random --wind moderate
  gen data/parts/wind-strong $MIX --flights "$(n 15)" --seed 502 --faults single --onset random --wind strong
  gen data/parts/wind-healthy-strong $MIX --flights "$(n 5)" --seed 503 --faults none --wind strong
  [ -f data/wind-test/manifest.json ] || merge data/wind-test data/parts/wind-{moderate,strong,healthy-strong} data/parts/healthy-moderate
}
cal_af() {  # HEALTHY_DATA OUT PER_AIRFRAME ROTOR_CHANNEL: one calibration file per airframe
  [ -d "$2" ] || "$BIN/python" -m training.protocols calibrate-airframes "$1" "$2" --per-airframe "$3" \
    --rotor-channel "$4"; }
data_f() {  # 8 training airframes; 4 unseen ones, each with separate healthy calibration flights
  gen data/parts/af-train $MIX --flights "$(n 100)" --seed 601 --faults single --onset random --wind light --airframes 8 --airframe-seed 1
  gen data/parts/af-train-healthy $MIX --flights "$(n 16)" --seed 602 --faults none --wind light --airframes 8 --airframe-seed 1
  [ -f data/af-train/manifest.json ] || merge data/af-train data/parts/af-train data/parts/af-train-healthy
  gen data/parts/af-test $MIX --flights "$(n 40)" --seed 603 --faults single --onset random --wind light --airframes 4 --airframe-seed 99
  gen data/parts/af-test-healthy $MIX --flights "$(n 8)" --seed 604 --faults none --wind light --airframes 4 --airframe-seed 99
  gen data/parts/af-cal $MIX --flights "$(n 8)" --seed 605 --faults none --wind light --airframes 4 --airframe-seed 99
  [ -f data/af-test/manifest.json ] || merge data/af-test data/parts/af-test data/parts/af-test-healthy
  cal_af data/parts/af-cal data/af-cal 1 auto
  cal_af data/parts/af-cal data/af-cal-2 2 auto  # two healthy flights per airframe
  # robustness: one healthy flight in moderate wind per test airframe as the only calibration
  gen data/parts/af-cal-windy $MIX --flights "$(n 4)" --seed 606 --faults none --wind moderate --airframes 4 --airframe-seed 99
  cal_af data/parts/af-cal-windy data/af-cal-windy 1 auto
  cal_af data/parts/af-cal data/af-cal-pwm 1 pwm
  # the training airframes' calibrations (their own healthy flights): what the shipped models'
  # damage-response correction is fitted on (fdi-train response), never the test airframes
  cal_af data/parts/af-train-healthy data/af-train-cal 2 auto
  cal_af data/parts/af-train-healthy data/af-train-cal-pwm 2 pwm
}

proto_a() { data_wide  # one member of the shipped RPM model alone, and the paper's network
  fit_eval a-rpm-w96-s1 data/main-wide training/configs/hexa-x-rpm.yaml
  # the paper's network on the same data and CPU budget (20 minutes on one core beside another run)
  fit_eval a-paper-w data/main-wide training/configs/paper.yaml
  # each window's estimate alone (--smooth-s 0), as every report before session 4 scored it
  # (a-rpm-ens2 and a-pwm-ens come from the `models` command)
  # the shipped RPM model's members alone (they come from the `models` command)
  for r in a-rpm-cgfree-s1 a-rpm-cgfree-s2; do
    if [ -f "runs/$r/baseline.json" ]; then "$BIN/fdi-train" export "runs/$r" --out "runs/$r/model.onnx" --name "$r"
      $EVAL --model "runs/$r/model.onnx" --data data/main-wide --out "reports/$r" --baseline "runs/$r/baseline.json"; fi
  done
  for r in a-rpm-ens2 a-pwm-ens a-paper-w; do
    if [ -f "runs/$r/model.onnx" ]; then $EVAL --model "runs/$r/model.onnx" --data data/main-wide \
      --out "reports/$r-window" --baseline "runs/$r/baseline.json" --smooth-s 0; fi
  done; }
proto_b() { data_main; fit_eval b-compact-w96-random data/main training/configs/compact-random.yaml; }
proto_c() { data_c; fit_eval c-paper-sim-w96 data/paper-sim training/configs/compact-w96.yaml
  fit_eval c-paper-sim-big data/paper-sim-big training/configs/compact-w96.yaml; }
proto_d() { data_d; fit_eval d-severities-w96 data/parts/sev-train training/configs/compact-w96.yaml data/parts/sev-test; }
proto_e() { data_e; fit_eval e-wind data/wind-train training/configs/compact.yaml data/wind-test
  fit_eval e-wind-w96 data/wind-train training/configs/compact-w96.yaml data/wind-test
  fit_eval e-wind-w96-cgfree data/wind-train training/configs/compact-w96-cgfree.yaml data/wind-test; }
ship_eval() {  # MODEL RUN REPORT [evaluate args...]: a shipped model on the unseen airframes,
  # with the ridge baseline of its training run RUN when that run is here
  local model=$1 run=$2 out=$3; shift 3
  local base=()
  if [ -f "runs/$run/baseline.json" ]; then base=(--baseline "runs/$run/baseline.json"); fi
  $EVAL --model "$model" --data data/af-test --out "reports/$out" --no-plots "${base[@]}" "$@"; }
proto_f() { data_f
  fit_eval f-airframes data/af-train training/configs/compact-airframes.yaml data/af-test
  $EVAL --model runs/f-airframes/model.onnx --data data/af-test --out reports/f-airframes-calibrated \
    --baseline runs/f-airframes/baseline.json --calibration data/af-cal
  # more data: the same 8 airframes plus the reference airframe's flights of data/main-wide
  data_wide
  [ -f data/af-train-big/manifest.json ] || merge data/af-train-big data/parts/main-{calm,light,moderate} \
    data/parts/main2-{calm,light,moderate} data/parts/healthy-{calm,light,moderate} data/parts/healthy2-mix \
    data/parts/wide-{calm,light,moderate} data/parts/af-train data/parts/af-train-healthy
  fit_eval f-airframes-big data/af-train-big training/configs/compact-airframes-big.yaml data/af-test
  $EVAL --model runs/f-airframes-big/model.onnx --data data/af-test --out reports/f-airframes-big-calibrated \
    --baseline runs/f-airframes-big/baseline.json --calibration data/af-cal
  # the single-airframe shipped model on the same unseen airframes, without and with calibration
  # (with the ridge baseline of its training run beside it, when that run is here)
  ship_eval models/hexa-x-rpm.onnx x-rpm-chunk8p-ens2 f-main-model
  ship_eval models/hexa-x-rpm.onnx x-rpm-chunk8p-ens2 f-main-model-calibrated --calibration data/af-cal
  ship_eval models/hexa-x-rpm.onnx x-rpm-chunk8p-ens2 f-main-model-baseline-only --calibration data/af-cal \
    --no-response-correction
  # calibrated from two healthy flights of each airframe, and from one in moderate wind
  for c in af-cal-2 af-cal-windy; do
    ship_eval models/hexa-x-rpm.onnx x-rpm-chunk8p-ens2 "f-main-model-$c" --calibration "data/$c"
    ship_eval models/hexa-x-rpm.onnx x-rpm-chunk8p-ens2 "f-main-model-$c-baseline-only" --calibration "data/$c" \
      --no-response-correction
  done
  # the motor-output model, the same way
  ship_eval models/hexa-x-pwm.onnx a-pwm-ens f-main-pwm
  ship_eval models/hexa-x-pwm.onnx a-pwm-ens f-main-pwm-calibrated --calibration data/af-cal-pwm
  ship_eval models/hexa-x-pwm.onnx a-pwm-ens f-main-pwm-baseline-only --calibration data/af-cal-pwm \
    --no-response-correction; }

member() {  # NAME DATA CONFIG INIT_SEED [fit args...]: one more network on the same split
  local name=$1 data=$2 cfg=$3 seed=$4; shift 4
  [ -f "runs/$name/baseline.json" ] || $FIT --data "$data" --out "runs/$name" --config "$cfg" \
    --init-seed "$seed" "$@"; }
ensemble_eval() {  # NAME DATA RUN...: the runs averaged in one graph, exported and evaluated
  local name=$1 data=$2; shift 2
  "$BIN/fdi-train" ensemble "$@" --out "runs/$name"
  "$BIN/fdi-train" export "runs/$name" --out "runs/$name/model.onnx" --name "$name"
  $EVAL --model "runs/$name/model.onnx" --data "$data" --out "reports/$name" \
    --baseline "runs/$name/baseline.json"; }

models() {  # the shipped models: ensembles of compact networks (the same split and normalisation)
  data_wide
  # RPM (session 5): two width-96 runs blind to the CG (hexa-x-rpm-cgfree.yaml), chosen on the
  # validation flights over the session-2 pair below (99.07 against 98.63 % all rotors published;
  # docs/evaluation.md (a)). Two runs at a time, one core each (threads: 1 in the configs), as
  # they were measured (session 5's pair, shipped in sessions 5-6).
  member a-rpm-cgfree-s1 data/main-wide training/configs/hexa-x-rpm-cgfree.yaml 1
  member a-rpm-cgfree-s2 data/main-wide training/configs/hexa-x-rpm-cgfree.yaml 2
  ensemble_eval a-rpm-cgfree-ens2 data/main-wide runs/a-rpm-cgfree-s1 runs/a-rpm-cgfree-s2
  $EVAL --model runs/a-rpm-cgfree-ens2/model.onnx --data data/main-wide --out reports/a-rpm-cgfree-ens2-window \
    --baseline runs/a-rpm-cgfree-ens2/baseline.json --smooth-s 0 --no-plots
  # RPM since session 7: the same network trained in chunks (hexa-x-rpm-chunk8-padded.yaml),
  # chosen over the pair above on the validation flights pooled with data/valb (100 more
  # validation flights, never trained on: 99.18 against 98.95 % all rotors; docs/evaluation.md (a))
  data_valb
  member x-rpm-chunk8p-s1 data/main-wide training/configs/hexa-x-rpm-chunk8-padded.yaml 1
  member x-rpm-chunk8p-s2 data/main-wide training/configs/hexa-x-rpm-chunk8-padded.yaml 2
  ensemble_eval x-rpm-chunk8p-ens2 data/main-wide runs/x-rpm-chunk8p-s1 runs/x-rpm-chunk8p-s2
  $EVAL --model runs/x-rpm-chunk8p-ens2/model.onnx --data data/main-wide --out reports/x-rpm-chunk8p-ens2-window \
    --baseline runs/x-rpm-chunk8p-ens2/baseline.json --smooth-s 0 --no-plots
  for r in a-rpm-cgfree-ens2 x-rpm-chunk8p-ens2; do
    $EVAL --model "runs/$r/model.onnx" --data data/valb --out "reports/valb-$r" --no-plots; done
  "$BIN/fdi-train" export runs/x-rpm-chunk8p-ens2 --out models/hexa-x-rpm.onnx --name hexa-x-rpm --metrics reports/x-rpm-chunk8p-ens2/metrics.json
  # the session-2 RPM model (shipped in sessions 2-4): a width-96 run and a width-64 run of 120
  # epochs (cut by its budget at 113), reading the rotor channels as they are
  member a-rpm-w96-s1 data/main-wide training/configs/hexa-x-rpm.yaml 1
  member a-rpm-w64-s1 data/main-wide training/configs/hexa-x-rpm-w64.yaml 1
  ensemble_eval a-rpm-ens2 data/main-wide runs/a-rpm-w96-s1 runs/a-rpm-w64-s1
  # the damage-response correction for calibrated vehicles, fitted on the 8 training airframes of
  # protocol (f) (not its test airframes)
  data_f
  "$BIN/fdi-train" response --model models/hexa-x-rpm.onnx --data data/af-train --calibration data/af-train-cal --write
  member a-rpm-w96-s2 data/main-wide training/configs/hexa-x-rpm.yaml 2  # the 3-member candidate
  ensemble_eval a-rpm-ens data/main-wide runs/a-rpm-w96-s1 runs/a-rpm-w64-s1 runs/a-rpm-w96-s2
  member a-pwm-w96-s1 data/main-wide training/configs/hexa-x-pwm.yaml 1
  member a-pwm-w96-s2 data/main-wide training/configs/hexa-x-pwm.yaml 2
  ensemble_eval a-pwm-ens data/main-wide runs/a-pwm-w96-s1 runs/a-pwm-w96-s2
  "$BIN/fdi-train" export runs/a-pwm-ens --out models/hexa-x-pwm.onnx --name hexa-x-pwm --metrics reports/a-pwm-ens/metrics.json
  "$BIN/fdi-train" response --model models/hexa-x-pwm.onnx --data data/af-train --calibration data/af-train-cal-pwm --write
  pwm_inflight_xl; }  # (it runs pwm_inflight first)
inflight_candidate() {  # NAME RUN...: runs/x-pwm-inflight-RUN... averaged in one graph
  # (runs/x-pwm-inflight-NAME), judged as the daemon runs it after the shipped PWM model's
  # baseline on the validation flights (data/main-val, valb, valc)
  local name="x-pwm-inflight-$1" r; shift
  local runs=(); for r in "$@"; do runs+=("runs/x-pwm-inflight-$r"); done
  "$BIN/fdi-train" ensemble "${runs[@]}" --out "runs/$name"
  "$BIN/fdi-train" export "runs/$name" --out "runs/$name/model.onnx" --name "$name"
  local pair=(--model models/hexa-x-pwm.onnx --in-flight-model "runs/$name/model.onnx" --no-plots
    --baseline "runs/$name/baseline.json" --in-flight-baseline auto)
  $EVAL "${pair[@]}" --data data/main-val --out "reports/val-$name"
  $EVAL "${pair[@]}" --data data/valb --out "reports/valb-$name"
  $EVAL "${pair[@]}" --data data/valc --out "reports/valc-$name"; }
pwm_inflight() {  # the motor-output model for after the in-flight baseline (session 9): runs on
  # flights calibrated by their own in-flight baseline (hexa-x-pwm-inflight.yaml), judged after
  # the shipped PWM model's baseline is learnt. The pair was chosen on the validation flights over
  # the shipped PWM model judging alone after it (98.36 against 96.03 % all rotors); the three
  # runs over the pair and over the pair with a 120-epoch run, on data/main-val, valb and valc
  # pooled (97.53 against 97.04 and 97.38 %; docs/evaluation.md (a))
  data_wide; data_valb; data_valc
  member x-pwm-inflight-s1 data/main-wide training/configs/hexa-x-pwm-inflight.yaml 1
  member x-pwm-inflight-s2 data/main-wide training/configs/hexa-x-pwm-inflight.yaml 2
  member x-pwm-inflight-s3 data/main-wide training/configs/hexa-x-pwm-inflight.yaml 3
  member x-pwm-inflight-e120-s4 data/main-wide training/configs/hexa-x-pwm-inflight.yaml 4 --epochs 120
  inflight_candidate ens2 s1 s2
  inflight_candidate ens3 s1 s2 s3
  inflight_candidate ens3b s1 s2 e120-s4
  local pair=(--model models/hexa-x-pwm.onnx --in-flight-model runs/x-pwm-inflight-ens3/model.onnx --no-plots
    --baseline runs/x-pwm-inflight-ens3/baseline.json --in-flight-baseline auto)
  $EVAL "${pair[@]}" --data data/main-wide --out reports/test-pwm-inflight-ens3
  # the shipped PWM model alone with the baseline, and without it
  for d in main-wide:test main-val:val; do
    $EVAL --model models/hexa-x-pwm.onnx --in-flight-model none --in-flight-baseline auto --data "data/${d%%:*}" \
      --out "reports/${d##*:}-shipped-pwm-ifb" --no-plots; done
  $EVAL --model models/hexa-x-rpm.onnx --in-flight-baseline on --data data/main-wide --out reports/test-shipped-rpm-ifb --no-plots
  $EVAL --model models/hexa-x-pwm.onnx --data data/main-wide --out reports/test-shipped-pwm --no-plots
  # the unseen airframes of (f): the RPM model learning each flight's baseline instead of a
  # calibration flight; the PWM model (and the pair) with it, without and with a calibration file
  data_f
  ship_eval models/hexa-x-rpm.onnx x-rpm-chunk8p-ens2 f-main-model-ifb --in-flight-baseline on
  ship_eval models/hexa-x-pwm.onnx a-pwm-ens f-main-pwm-ifb --in-flight-baseline auto --in-flight-model none
  ship_eval models/hexa-x-pwm.onnx a-pwm-ens f-main-pwm-cal-ifb --in-flight-baseline auto --in-flight-model none \
    --calibration data/af-cal-pwm
  ship_eval models/hexa-x-pwm.onnx x-pwm-inflight-ens3 f-main-pwm-inflight --in-flight-baseline auto \
    --in-flight-model runs/x-pwm-inflight-ens3/model.onnx
  ship_eval models/hexa-x-pwm.onnx x-pwm-inflight-ens3 f-main-pwm-cal-inflight --in-flight-baseline auto \
    --in-flight-model runs/x-pwm-inflight-ens3/model.onnx --calibration data/af-cal-pwm
  # x-pwm-inflight-ens3 was models/hexa-x-pwm-inflight.onnx in session 9; pwm_inflight_xl's
  # model since session 10
}
pwm_inflight_xl() {  # session 10: the model for after the in-flight baseline on more training
  # flights (the shipped hexa-x-pwm-inflight.onnx since). The same network and recipe on
  # data/main-xl (1,034 training flights against 554) and data/main-xxl (1,994); judged as the
  # daemon runs it, after the shipped PWM model's baseline is learnt, on data/main-val, valb and
  # valc pooled (the rule fixed before scoring: the higher all-rotors figure there; a two-run
  # xxl model would be shipped over the three-run xl model only if as good: fewer members, less
  # time per window). docs/evaluation.md (a), session 10.
  pwm_inflight  # session 9's runs
  data_xxl
  local s
  for s in 1 2 3; do
    member "x-pwm-inflight-xl-s$s" data/main-xl training/configs/hexa-x-pwm-inflight-xl.yaml "$s"; done
  for s in 1 2; do
    member "x-pwm-inflight-xxl-s$s" data/main-xxl training/configs/hexa-x-pwm-inflight-xxl.yaml "$s"; done
  inflight_candidate ens4 s1 s2 s3 e120-s4  # session 9's runs and the 120-epoch one: one more member
  inflight_candidate xl-ens2 xl-s1 xl-s2
  inflight_candidate xl-ens3 xl-s1 xl-s2 xl-s3
  inflight_candidate xxl-ens2 xxl-s1 xxl-s2
  local name=x-pwm-inflight-xl-ens3  # the choice
  local pair=(--model models/hexa-x-pwm.onnx --in-flight-model "runs/$name/model.onnx"
    --baseline "runs/$name/baseline.json" --in-flight-baseline auto)
  $EVAL "${pair[@]}" --data data/main-wide --out "reports/test-pwm-inflight-xl-ens3"
  data_f
  ship_eval models/hexa-x-pwm.onnx "$name" f-main-pwm-inflight-xl --in-flight-baseline auto \
    --in-flight-model "runs/$name/model.onnx"
  ship_eval models/hexa-x-pwm.onnx "$name" f-main-pwm-cal-inflight-xl --in-flight-baseline auto \
    --in-flight-model "runs/$name/model.onnx" --calibration data/af-cal-pwm
  "$BIN/fdi-train" export "runs/$name" --out models/hexa-x-pwm-inflight.onnx --name hexa-x-pwm-inflight \
    --metrics reports/test-pwm-inflight-xl-ens3/metrics.json; }

explore() {  # session 3's runs that were not shipped (docs/evaluation.md (a)): longer, wider
  data_wide
  member a-rpm-w96l-s1 data/main-wide training/configs/hexa-x-rpm-long.yaml 11
  member a-rpm-w96l-s2 data/main-wide training/configs/hexa-x-rpm-long.yaml 12
  "$BIN/fdi-train" ensemble runs/a-rpm-w96l-s1 runs/a-rpm-w96l-s2 --out runs/a-rpm-ens-l2
  member a-rpm-w128-s1 data/main-wide training/configs/hexa-x-rpm-w128.yaml 1
  # session 4: 300 more training-only flights with a 2.5x wider per-flight CG shift
  gen data/parts/cgwide-calm $MIX --flights "$(n 100)" --seed 131 --faults single --onset random --wind calm --max-severity 0.28 --cg-spread-mm 5
  gen data/parts/cgwide-light $MIX --flights "$(n 100)" --seed 132 --faults single --onset random --wind light --max-severity 0.28 --cg-spread-mm 5
  gen data/parts/cgwide-moderate $MIX --flights "$(n 100)" --seed 133 --faults single --onset random --wind moderate --max-severity 0.28 --cg-spread-mm 5
  [ -f data/main-cgwide/manifest.json ] || merge data/main-cgwide data/parts/main-{calm,light,moderate} \
    data/parts/main2-{calm,light,moderate} data/parts/healthy-{calm,light,moderate} data/parts/healthy2-mix \
    data/parts/wide-{calm,light,moderate} data/parts/cgwide-{calm,light,moderate}
  member x-rpm-w96-cgwide-s1 data/main-cgwide training/configs/hexa-x-rpm-cgwide.yaml 1
  # session 5: the motor-output member blind to the CG (worse on the validation flights)
  member x-pwm-cgfree-s1 data/main-wide training/configs/hexa-x-pwm-cgfree.yaml 1; }

val_eval() {  # NAME: the run exported and scored on the validation flights of data/main-wide
  # (data/main-val, `python -m training.protocols val-flights`), where the variants are compared
  "$BIN/fdi-train" export "runs/$1" --out "runs/$1/model.onnx" --name "$1"
  $EVAL --model "runs/$1/model.onnx" --data data/main-val --out "reports/val-$1" --no-plots; }
chunks() {  # session 6: the shipped RPM members' network trained in chunks (docs/evaluation.md,
  # Speed), against the same network trained window by window, on the validation flights
  data_wide
  [ -d data/main-val ] || "$BIN/python" -m training.protocols val-flights data/main-wide data/main-val
  member a-rpm-cgfree-s1 data/main-wide training/configs/hexa-x-rpm-cgfree.yaml 1
  member a-rpm-cgfree-s2 data/main-wide training/configs/hexa-x-rpm-cgfree.yaml 2
  member x-rpm-valid-s1 data/main-wide training/configs/hexa-x-rpm-valid.yaml 1
  member x-rpm-valid-s2 data/main-wide training/configs/hexa-x-rpm-valid.yaml 2
  member a-rpm-chunk-s1 data/main-wide training/configs/hexa-x-rpm-chunk16.yaml 1
  member a-rpm-chunk8-s1 data/main-wide training/configs/hexa-x-rpm-chunk8.yaml 1
  member a-rpm-chunk8-s2 data/main-wide training/configs/hexa-x-rpm-chunk8.yaml 2
  member a-rpm-chunk8l-s1 data/main-wide training/configs/hexa-x-rpm-chunk8-long.yaml 1
  member x-rpm-chunk8-last-s1 data/main-wide training/configs/hexa-x-rpm-chunk8-last.yaml 1
  member x-rpm-chunk8b512-s1 data/main-wide training/configs/hexa-x-rpm-chunk8-b512.yaml 1
  member x-rpm-chunk8b512-s2 data/main-wide training/configs/hexa-x-rpm-chunk8-b512.yaml 2
  "$BIN/fdi-train" ensemble runs/a-rpm-cgfree-s1 runs/a-rpm-cgfree-s2 --out runs/a-rpm-cgfree-ens2
  "$BIN/fdi-train" ensemble runs/a-rpm-chunk8-s1 runs/a-rpm-chunk8-s2 --out runs/a-rpm-chunk8-ens2
  "$BIN/fdi-train" ensemble runs/x-rpm-chunk8b512-s1 runs/x-rpm-chunk8b512-s2 --out runs/x-rpm-chunk8b512-ens2
  for r in a-rpm-cgfree-s1 a-rpm-cgfree-s2 a-rpm-cgfree-ens2 x-rpm-valid-s1 x-rpm-valid-s2 \
    a-rpm-chunk-s1 a-rpm-chunk8-s1 a-rpm-chunk8-s2 a-rpm-chunk8-ens2 a-rpm-chunk8l-s1 \
    x-rpm-chunk8-last-s1 x-rpm-chunk8b512-s1 x-rpm-chunk8b512-s2 x-rpm-chunk8b512-ens2; do
    val_eval "$r"; done
  $EVAL --model models/hexa-x-rpm.onnx --data data/main-val --out reports/val-shipped --no-plots
  # scored once on the test flights for the report (not selected on them)
  $EVAL --model runs/x-rpm-chunk8b512-ens2/model.onnx --data data/main-wide --out reports/x-rpm-chunk8b512-ens2 \
    --baseline runs/x-rpm-chunk8b512-s1/baseline.json; }

xl() {  # session 7: the chunked members on 1.9x the training flights (data/main-xl), RPM and
  # motor outputs, against the shipped models on the validation flights
  data_xl
  [ -d data/main-val ] || "$BIN/python" -m training.protocols val-flights data/main-wide data/main-val
  member x-rpm-chunk8xl-s1 data/main-xl training/configs/hexa-x-rpm-chunk8-xl.yaml 1
  member x-rpm-chunk8xl-s2 data/main-xl training/configs/hexa-x-rpm-chunk8-xl.yaml 2
  member x-pwm-chunk8xl-s1 data/main-xl training/configs/hexa-x-pwm-chunk8-xl.yaml 1
  member x-pwm-chunk8xl-s2 data/main-xl training/configs/hexa-x-pwm-chunk8-xl.yaml 2
  "$BIN/fdi-train" ensemble runs/x-rpm-chunk8xl-s1 runs/x-rpm-chunk8xl-s2 --out runs/x-rpm-chunk8xl-ens2
  "$BIN/fdi-train" ensemble runs/x-pwm-chunk8xl-s1 runs/x-pwm-chunk8xl-s2 --out runs/x-pwm-chunk8xl-ens2
  for r in x-rpm-chunk8xl-s1 x-rpm-chunk8xl-s2 x-rpm-chunk8xl-ens2 \
    x-pwm-chunk8xl-s1 x-pwm-chunk8xl-s2 x-pwm-chunk8xl-ens2; do val_eval "$r"; done
  $EVAL --model models/hexa-x-rpm.onnx --data data/main-val --out reports/val-shipped --no-plots
  $EVAL --model models/hexa-x-pwm.onnx --data data/main-val --out reports/val-shipped-pwm --no-plots; }

edges() {  # session 7: what the padded network's outputs at the window's edges are worth (interior:
  # pooling only the outputs that reach no padding), and the padded network trained in chunks
  data_wide
  [ -d data/main-val ] || "$BIN/python" -m training.protocols val-flights data/main-wide data/main-val
  member x-rpm-interior-s1 data/main-wide training/configs/hexa-x-rpm-interior.yaml 1
  member x-rpm-interior-s2 data/main-wide training/configs/hexa-x-rpm-interior.yaml 2
  member x-rpm-chunk8p-s1 data/main-wide training/configs/hexa-x-rpm-chunk8-padded.yaml 1
  member x-rpm-chunk8p-s2 data/main-wide training/configs/hexa-x-rpm-chunk8-padded.yaml 2
  "$BIN/fdi-train" ensemble runs/x-rpm-chunk8p-s1 runs/x-rpm-chunk8p-s2 --out runs/x-rpm-chunk8p-ens2
  for r in x-rpm-interior-s1 x-rpm-interior-s2 x-rpm-chunk8p-s1 x-rpm-chunk8p-s2 x-rpm-chunk8p-ens2; do
    val_eval "$r"; done; }

pwm_chunks() {  # session 8: the motor-output members' (padded) network trained in chunks as the
  # shipped RPM members since session 7, against the shipped motor-output model on the
  # validation flights (88.68 against 90.82 % all rotors: not shipped; docs/evaluation.md (a))
  data_wide
  [ -d data/main-val ] || "$BIN/python" -m training.protocols val-flights data/main-wide data/main-val
  member x-pwm-chunk8p-s1 data/main-wide training/configs/hexa-x-pwm-chunk8-padded.yaml 1
  member x-pwm-chunk8p-s2 data/main-wide training/configs/hexa-x-pwm-chunk8-padded.yaml 2
  "$BIN/fdi-train" ensemble runs/x-pwm-chunk8p-s1 runs/x-pwm-chunk8p-s2 --out runs/x-pwm-chunk8p-ens2
  for r in x-pwm-chunk8p-s1 x-pwm-chunk8p-s2 x-pwm-chunk8p-ens2; do val_eval "$r"; done
  $EVAL --model models/hexa-x-pwm.onnx --data data/main-val --out reports/val-shipped-pwm --no-plots; }

real() {  # motor-output shares of a real quadcopter with a cut propeller (training/crazypad.py)
  "$BIN/fdi-train" crazypad --data ../shared/data/fault_datasets/crazypad --out reports/crazypad; }

data_quad() {  # quad-X on the realistic simulator (every realism effect on, drawn per vehicle and
  # flight): 50 drawn airframes (10 per part), severities 0-20 % from a random onset, 40 healthy
  local q="--frame quad-x --duration 60 --mission mix --airframes 10"
  gen data/parts/q-calm $q --flights "$(n 50)" --seed 601 --airframe-seed 61 --faults single --onset random --wind calm
  gen data/parts/q-light $q --flights "$(n 50)" --seed 602 --airframe-seed 62 --faults single --onset random --wind light
  gen data/parts/q-moderate $q --flights "$(n 40)" --seed 603 --airframe-seed 63 --faults single --onset random --wind moderate
  gen data/parts/q-healthy-light $q --flights "$(n 20)" --seed 604 --airframe-seed 64 --faults none --wind light
  gen data/parts/q-healthy-moderate $q --flights "$(n 20)" --seed 605 --airframe-seed 65 --faults none --wind moderate
  [ -f data/quad/manifest.json ] || merge data/quad data/parts/q-{calm,light,moderate,healthy-light,healthy-moderate}
}
quad() {  # models/quad-x-pwm.onnx and quad-x-pwm-inflight.onnx: a compact network on data/quad's
  # training flights as they are (the daemon's model until the in-flight baseline is learnt, and
  # with an airframe calibration), one on the same flights calibrated by their own in-flight
  # baseline (for after it), scored on the split's held-out test flights
  data_quad
  fit_eval quad-x-pwm data/quad training/configs/quad-x-pwm.yaml data/quad --no-plots --in-flight-baseline auto \
    --in-flight-model none
  $EVAL --model runs/quad-x-pwm/model.onnx --data data/quad --out reports/quad-x-pwm-noifb \
    --baseline runs/quad-x-pwm/baseline.json --no-plots
  local inf=runs/quad-x-pwm-inflight
  [ -f "$inf/baseline.json" ] || $FIT --data data/quad --out "$inf" --config training/configs/quad-x-pwm-inflight.yaml
  "$BIN/fdi-train" export "$inf" --out "$inf/model.onnx" --name quad-x-pwm-inflight
  $EVAL --model runs/quad-x-pwm/model.onnx --in-flight-model "$inf/model.onnx" --in-flight-baseline auto \
    --data data/quad --out reports/quad-x-pwm-pair --baseline "$inf/baseline.json" --no-plots
  "$BIN/fdi-train" export runs/quad-x-pwm --out models/quad-x-pwm.onnx --name quad-x-pwm \
    --metrics reports/quad-x-pwm-pair/metrics.json
  "$BIN/fdi-train" export "$inf" --out models/quad-x-pwm-inflight.onnx --name quad-x-pwm-inflight \
    --metrics reports/quad-x-pwm-pair/metrics.json
  "$BIN/python" -m training.noisefloor --sim data/quad --out reports/noisefloor-quad.json; }
realflights() {  # docs/real-flights.md, real vehicles: the rrc, andy and discuss logs (../shared)
  "$BIN/python" -m training.realflights --logs ../shared/data/real_logs --out docs/real-flights.md; }

case "${1:-all}" in
  data) data_main; data_wide; data_c; data_d; data_e; data_f ;;
  a) proto_a ;; b) proto_b ;; c) proto_c ;; d) proto_d ;; e) proto_e ;; f) proto_f ;;
  models) models ;;
  chunks) chunks ;;
  xl) xl ;;
  edges) edges ;;
  pwm-chunks) pwm_chunks ;;
  pwm-inflight) pwm_inflight ;;
  pwm-inflight-xl) pwm_inflight_xl ;;
  explore) explore ;;
  real) real ;;
  quad-data) data_quad ;;
  quad) quad ;;
  realflights) realflights ;;
  all) models; proto_a; proto_b; proto_c; proto_d; proto_e; proto_f; real ;;
  *) echo "usage: $0 data|a|b|c|d|e|f|models|chunks|xl|edges|pwm-chunks|pwm-inflight|pwm-inflight-xl|explore|real|quad-data|quad|realflights|all" >&2; exit 2 ;;
esac
