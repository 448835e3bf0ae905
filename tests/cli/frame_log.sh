#!/usr/bin/env bash
# `gridloc localize --frame-log` on the tiny simulated run: every row has the header's columns;
# a frame that ran FMT matching carries its match (pose, points, refused flag, integrity
# residual, CUSUM statistic) within 0.3 m of the estimate when tracking; ml frames leave the
# match columns empty; the motion errors' columns are on every row. Usage: frame_log.sh GRIDLOC
set -euo pipefail
bin=$1
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
"$bin" simulate --scenario tiny --seed 1 --out "$dir/run" > /dev/null 2>&1
"$bin" map build --dataset "$dir/run/mapping" --out "$dir/map" > /dev/null 2>&1
for method in fmt ml; do
  "$bin" localize --dataset "$dir/run/localization" --map "$dir/map" --method "$method" \
    --frames 0:60 --out "$dir/$method.txt" --report "$dir/$method.json" \
    --frame-log "$dir/$method.csv" > /dev/null 2>&1
  # The estimate per stamp, then the log.
  awk -F, -v method="$method" '
    FNR == NR { if ($1 !~ /^#/) { split($0, f, " "); ex[f[1] + 0] = f[2]; ey[f[1] + 0] = f[3] }; next }
    FNR == 1 {
      n = NF
      for (i = 1; i <= NF; ++i) col[$i] = i
      split("stamp status fmt_ms match_x match_y match_yaw match_points match_refused " \
            "residual_m cusum_m gyro_bias_deg_s odometry_scale", want, " ")
      for (w in want) if (!(want[w] in col)) { print "no column " want[w]; bad = 1; exit 1 }
      next
    }
    NF != n { print "row " FNR " has " NF " fields, the header " n; bad = 1; exit 1 }
    $col["odometry_scale"] == "" { print "no odometry scale: " $0; bad = 1; exit 1 }
    method == "ml" && ($col["match_points"] != 0 || $col["match_x"] != "") {
      print "ml frame with a map match: " $0; bad = 1; exit 1
    }
    method == "fmt" && $col["fmt_ms"] > 0 {
      if ($col["match_points"] <= 0 || $col["match_x"] == "" || $col["cusum_m"] == "") {
        print "FMT frame without its match: " $0; bad = 1; exit 1
      }
      ++matched
      s = $col["stamp"] + 0
      if ($col["status"] == "tracking" && s in ex) {
        d = sqrt(($col["match_x"] - ex[s]) ^ 2 + ($col["match_y"] - ey[s]) ^ 2)
        if (d > worst) worst = d
        ++near
      }
    }
    END {
      if (bad) exit 1
      if (FNR < 50 || (method == "fmt" && (near < 30 || worst > 0.3))) {
        print method ": " FNR - 1 " rows, " near + 0 " tracking matches, the farthest " worst " m"
        exit 1
      }
      print method ": " FNR - 1 " rows; " matched + 0 " FMT matches, the farthest of " near + 0 \
            " tracking ones " worst + 0 " m from the estimate"
    }' "$dir/$method.txt" "$dir/$method.csv"
done

# Outages: frames 25-32 and 50-57 of 0:60 without a point, dead-reckoned; the others matched.
"$bin" localize --dataset "$dir/run/localization" --map "$dir/map" --frames 0:60 \
  --outages "25 8" --out "$dir/o.txt" --report "$dir/o.json" --frame-log "$dir/o.csv" \
  > /dev/null 2>&1
awk -F, '
  FNR == 1 { for (i = 1; i <= NF; ++i) col[$i] = i; next }
  {
    k = $col["frame"]; out = (k >= 25 && k < 33) || (k >= 50 && k < 58)
    if (out && ($col["points"] != 0 || $col["status"] == "tracking")) { print "outage frame: " $0; exit 1 }
    if (!out && $col["status"] == "tracking") ++tracked
    outages += out
  }
  END {
    if (outages != 16 || tracked < 30) { print outages " outage frames, " tracked " tracked"; exit 1 }
    print "outages: " outages " frames dead-reckoned, " tracked " of the rest tracked"
  }' "$dir/o.csv"
for bad in "10 10" "0 0" "10" "x 2" "10 2 3"; do
  if "$bin" localize --dataset "$dir/run/localization" --map "$dir/map" --outages "$bad" \
    --out "$dir/b.txt" --report "$dir/b.json" 2> "$dir/err.txt"; then
    echo "--outages \"$bad\" accepted"; exit 1
  fi
  grep -q -- "--outages must be" "$dir/err.txt" || { cat "$dir/err.txt"; exit 1; }
done

# Odometry outages (1 s of every 2 s from 2 s on) with the scans' LiDAR odometry fused: the
# report counts the registrations fused and refused by the gate, and the run keeps tracking.
"$bin" localize --dataset "$dir/run/localization" --map "$dir/map" --method fmt --frames 0:60 \
  --lidar-odometry on --odometry-outages "2 1" --out "$dir/w.txt" --report "$dir/w.json" \
  --frame-log "$dir/w.csv" > "$dir/w.out" 2>&1
grep -q "registrations refused by the gate" "$dir/w.out" || { cat "$dir/w.out"; exit 1; }
fused=$(sed -n 's/.*"lidar_odometry_fused": *\([0-9]*\).*/\1/p' "$dir/w.json")
refused=$(sed -n 's/.*"lidar_odometry_refused": *\([0-9]*\).*/\1/p' "$dir/w.json")
tracked=$(awk -F, 'FNR == 1 { for (i = 1; i <= NF; ++i) col[$i] = i; next }
  $col["status"] == "tracking" { ++n } END { print n + 0 }' "$dir/w.csv")
if [ -z "$fused" ] || [ -z "$refused" ] || [ "$fused" -lt 30 ] || [ "$tracked" -lt 45 ]; then
  echo "odometry outages: ${fused:-no} fused, ${refused:-no} refused, $tracked tracking"; exit 1
fi
echo "odometry outages: $fused registrations fused, $refused refused, $tracked frames tracking"
for bad in "2 2" "0 0" "2" "x 1" "2 1 3" "inf 1"; do
  if "$bin" localize --dataset "$dir/run/localization" --map "$dir/map" --odometry-outages "$bad" \
    --out "$dir/b.txt" --report "$dir/b.json" 2> "$dir/err.txt"; then
    echo "--odometry-outages \"$bad\" accepted"; exit 1
  fi
  grep -q -- "--odometry-outages must be" "$dir/err.txt" || { cat "$dir/err.txt"; exit 1; }
done

# The LiDAR odometry's range weighting and Gaussian splat (LidarOdometryOptions::range_exponent,
# splat_sigma), in the localizer and in `gridloc odometry`: accepted at 1 and 0.7, refused when
# not a number or outside [0, 4].
"$bin" localize --dataset "$dir/run/localization" --map "$dir/map" --method fmt --frames 0:30 \
  --lidar-odometry on --lidar-range-exponent 1 --lidar-splat-sigma 0.7 --out "$dir/e.txt" \
  --report "$dir/e.json" > "$dir/e.out" 2>&1 || { cat "$dir/e.out"; exit 1; }
"$bin" odometry --dataset "$dir/run/localization" --frames 0:30 --range-exponent 1 \
  --splat-sigma 0.7 --out "$dir/o.txt" --report "$dir/o.json" > "$dir/o.out" 2>&1 ||
  { cat "$dir/o.out"; exit 1; }
grep -q '"pair_translation_error_median_m"' "$dir/o.json" || { cat "$dir/o.json"; exit 1; }
for flag in range-exponent splat-sigma; do
  for bad in x 5 -1; do
    if "$bin" localize --dataset "$dir/run/localization" --map "$dir/map" --method fmt \
      --lidar-odometry on "--lidar-$flag" "$bad" --out "$dir/b.txt" --report "$dir/b.json" \
      2> "$dir/err.txt"; then
      echo "--lidar-$flag $bad accepted"; exit 1
    fi
    grep -q "${flag%%-*}.${flag#*-}" "$dir/err.txt" || { cat "$dir/err.txt"; exit 1; }
    if "$bin" odometry --dataset "$dir/run/localization" "--$flag" "$bad" \
      --out "$dir/b.txt" --report "$dir/b.json" > /dev/null 2> "$dir/err.txt"; then
      echo "odometry --$flag $bad accepted"; exit 1
    fi
    grep -q "${flag%%-*}.${flag#*-}" "$dir/err.txt" || { cat "$dir/err.txt"; exit 1; }
  done
done
echo "range exponent, splat sigma: accepted at 1 and 0.7, refused when not a number or outside [0, 4]"

# --stated-noise auto (the default) takes the noise a log states: the simulated run states its
# simulator's (sensor.txt), so the fmt run above took it; a value other than auto, on or off is
# refused.
grep -q '"stated_noise": *"on"' "$dir/fmt.json" || { echo "stated noise not taken"; exit 1; }
if "$bin" localize --dataset "$dir/run/localization" --map "$dir/map" --stated-noise maybe \
  --out "$dir/b.txt" --report "$dir/b.json" 2> "$dir/err.txt"; then
  echo "--stated-noise maybe accepted"; exit 1
fi
grep -q -- "--stated-noise must be auto, on or off" "$dir/err.txt" || { cat "$dir/err.txt"; exit 1; }
echo "stated noise: taken by default from the simulated run's sensor.txt; 'maybe' refused"
