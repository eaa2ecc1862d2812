"""The floor of what the report's loop can cost: the same ODE as a bare C program.

Classic RK4 with 1 ms steps and the gains from rr_arm.scipy_loop, compiled
here with the system's C compiler when there is one; rr_arm.bench times it
beside the scipy loop and rr_arm's own.
"""

import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

# The report's closed loop in C: θ' = −K_k (FK(θ) − x̄_k) over each knot
# interval, classic RK4 with 1 ms steps; reads the knots and gains on stdin,
# prints the final tip and the seconds its loop took.
C_LOOP = r"""
#include <math.h>
#include <stdio.h>
#include <time.h>
static double l1, l2;
static void rhs(const double q[2], const double K[4], const double x[2], double dq[2]) {
  double c1 = cos(q[0]), s1 = sin(q[0]), c12 = cos(q[0] + q[1]), s12 = sin(q[0] + q[1]);
  double e0 = l1 * c1 + l2 * c12 - x[0], e1 = l1 * s1 + l2 * s12 - x[1];
  dq[0] = -(K[0] * e0 + K[1] * e1);
  dq[1] = -(K[2] * e0 + K[3] * e1);
}
int main(void) {
  int count, i, k;
  double h, duration, q[2], K[4096 * 4], x[4096 * 2];
  if (scanf("%lf %lf %d %lf %lf %lf %lf", &l1, &l2, &count, &h, &duration, &q[0], &q[1]) != 7)
    return 1;
  for (k = 0; k < count; ++k)
    if (scanf("%lf %lf %lf %lf %lf %lf", &x[2 * k], &x[2 * k + 1], &K[4 * k], &K[4 * k + 1],
              &K[4 * k + 2], &K[4 * k + 3]) != 6)
      return 1;
  struct timespec start, stop;
  clock_gettime(CLOCK_MONOTONIC, &start);
  int steps = (int)(duration / 1e-3 + 0.5);
  double dt = duration / steps;
  for (i = 0; i < steps; ++i) {
    int held = (int)floor(i * dt / h + 1e-6) + 1;
    if (held > count - 1) held = count - 1;
    const double *Kk = &K[4 * held], *xk = &x[2 * held];
    double k1[2], k2[2], k3[2], k4[2], t[2];
    rhs(q, Kk, xk, k1);
    t[0] = q[0] + 0.5 * dt * k1[0]; t[1] = q[1] + 0.5 * dt * k1[1]; rhs(t, Kk, xk, k2);
    t[0] = q[0] + 0.5 * dt * k2[0]; t[1] = q[1] + 0.5 * dt * k2[1]; rhs(t, Kk, xk, k3);
    t[0] = q[0] + dt * k3[0]; t[1] = q[1] + dt * k3[1]; rhs(t, Kk, xk, k4);
    q[0] += dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]);
    q[1] += dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]);
  }
  clock_gettime(CLOCK_MONOTONIC, &stop);
  printf("%.12g %.12g %.9g\n", l1 * cos(q[0]) + l2 * cos(q[0] + q[1]),
         l1 * sin(q[0]) + l2 * sin(q[0] + q[1]),
         (stop.tv_sec - start.tv_sec) + 1e-9 * (stop.tv_nsec - start.tv_nsec));
  return 0;
}
"""


def run_c_loop(scenario, *, runs=9):
    """Runs the bare C loop ``runs`` times on the report's arm towards ``scenario``'s goal.

    Returns:
        (the seconds of each run's loop, the final tip (m), the compiler), or
        None where no C compiler is found.
    """
    from rr_arm.scipy_loop import fk, gain, ik, jacobian, straight_quintic

    compiler = shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        return None
    lengths, h, duration = (0.5, 0.5), 0.1, 5.0
    start = fk(np.array([0.1, 0.1]), lengths)
    goal = np.array(scenario.trajectory.goal, dtype=float)
    knots = [straight_quintic(k * h, start, goal, duration) for k in range(51)]
    lines = [f"0.5 0.5 51 {h!r} {scenario.simulation.duration!r} 0.1 0.1"]
    for x in knots:
        K = gain(jacobian(ik(x, lengths), lengths), np.eye(2), np.eye(2), "report", h)
        lines.append(" ".join(repr(float(v)) for v in (*x, *K.ravel())))
    with tempfile.TemporaryDirectory() as folder:
        source, program = Path(folder) / "loop.c", Path(folder) / "loop"
        source.write_text(C_LOOP)
        subprocess.run([compiler, "-O2", "-o", str(program), str(source), "-lm"], check=True)
        outputs = [
            subprocess.run(
                [str(program)], input="\n".join(lines), capture_output=True, text=True, check=True
            ).stdout.split()
            for _ in range(runs)
        ]
    return [float(run[2]) for run in outputs], [float(v) for v in outputs[0][:2]], compiler
