#!/usr/bin/env bash
# The test suite's mutation checks (issue 28; docs/benchmarks.md, "The test suite's budget"): break
# the code on purpose, one edit at a time, in a copy of HEAD, and run the resized default-suite test
# that must catch it. Prints each mutation with pytest's exit status (1 = caught) and the first
# failure line. Usage: bash benchmarks/mutation_checks.sh   (about 3 minutes; needs .venv)
set -u
SRC=$(cd "$(dirname "$0")/.." && pwd)
MUT=$(mktemp -d)
LOGS=$(mktemp -d)
PY=$SRC/.venv/bin/python
run() {  # name, file, python-replace-from, python-replace-to, test node
  rm -rf "$MUT"; mkdir -p "$MUT"
  (cd "$SRC" && git archive HEAD) | tar -x -C "$MUT"
  $PY - "$MUT/$2" "$3" "$4" <<'PY'
import sys, pathlib
p, a, b = sys.argv[1:]
s = pathlib.Path(p).read_text()
assert s.count(a) == 1, (p, a, s.count(a))
pathlib.Path(p).write_text(s.replace(a, b))
PY
  cd "$MUT" || exit 1
  start=$SECONDS
  SAFEGUARD_NN_CACHE_DIR="$LOGS/aoti" PYTHONPATH="$MUT" timeout 900 "$PY" -m pytest -q -p no:cacheprovider -o addopts="" \
    -m "not slow" -x "$5" >"$LOGS/$1.log" 2>&1
  rc=$?
  echo "$1: pytest rc=$rc ($((SECONDS - start)) s) $(grep -E '^(FAILED|E  )' "$LOGS/$1.log" | head -2 | tr '\n' ' ' | cut -c1-300)"
  cd "$SRC" || exit 1
}
run kappa_threshold safeguard_nn/guidance/kappa.py "    s_zeta = S(zeta)
    w = z if" "    s = s - 0.05  # MUTATION
    s_zeta = S(zeta)
    w = z if" "tests/test_unicycle.py::test_theorem2_random_encounters_stay_outside"
run moving_velocity_ignored safeguard_nn/guidance/kappa.py '    """The threshold s of κ for an obstacle moving at ``velocity``, and whether it is feasible.' '    """The threshold s of κ for an obstacle moving at ``velocity``, and whether it is feasible.
    MUTATION: the velocity is ignored."""
    velocity = velocity * 0.0
    """' "tests/test_moving_obstacles.py::test_moving_theorem2_random_encounters_stay_outside"
run otter_side_from_nominal safeguard_nn/guidance/law.py "    course = safeguard(nom.course, z_o, threshold, params.side_tolerance, side_ref, rule)" "    course = safeguard(nom.course, z_o, threshold, params.side_tolerance, None, rule)  # MUTATION" "tests/test_otter_guarantee.py"
run adjoint_scaled safeguard_nn/sim/_fused/rk4.py "            grads.append(acc[offset : offset + n].view(shape))" "            grads.append(1.1 * acc[offset : offset + n].view(shape))  # MUTATION" "tests/test_closed_loop.py::test_gradient_agrees_with_finite_differences"
run sigma_phi_offset safeguard_nn/saturation/laws.py "        x = B / self.a_phi(B, y)
        return torch.tanh(x + offset if offset else x)" "        x = B / self.a_phi(B, y)
        return torch.tanh(x + offset if offset else x) - 0.1  # MUTATION: sigma(0) != 0" "tests/test_encounters.py::test_unicycle_with_fresh_network_never_enters"
rm -rf "$MUT"
echo "logs: $LOGS"
