#!/bin/bash
# experiment 35: gimbal authority (travel limit at nominal gain) against the gain; 10^4 starts of seed 0
# SPREAD_RUN: a -60m-gain-spread recipe run (seed 0); G07LONG_RUN: a -60m-gain07-long run (seed 0)
O=${OUT:-docs/runs/authority}; mkdir -p $O
run() { # name policy args...
  n=$1; p=$2; shift 2
  rajs-eval --policy $p --episodes 10000 --seed 0 --workers 2 --no-progress --json $O/$n.json "$@" > $O/$n.txt 2>&1
  echo "$n $(grep 'success rate' $O/$n.txt)"
}
run shipped-travel0.7 policies/shipped.pt --gimbal-travel 0.7
run spread-travel0.7 SPREAD_RUN/spread-tuned/policy.pt --gimbal-travel 0.7
run g07-104M-travel0.7 G07LONG_RUN/weak/policies/policy-000104010496.pt --gimbal-travel 0.7
run shipped-travel0.8 policies/shipped.pt --gimbal-travel 0.8
run shipped-travel0.9 policies/shipped.pt --gimbal-travel 0.9
run guide-nominal guide
run guide-travel0.7 guide --gimbal-travel 0.7
run guide-gain0.7 guide --gimbal-gain 0.7
echo done
