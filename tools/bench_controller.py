"""The controller's share of a tick and the planner's time per plan (issue 3).

Runs the fused controller on the paper's worlds with full noise, timing every ``act()``
and every planner update that produced a plan, inside one process run. Target: a plan
under 5 ms, so that the 10 Hz loop never waits.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from nomad_pymunk import worldfile
from nomad_pymunk.sim import Simulation

ROOT = Path(__file__).resolve().parent.parent
WORLDS = ("fig3-hidden-extent", "fig6-noisy", "several", "fig5-worst-case")


def bench_controller(seeds: int = 2) -> dict[str, float]:
    acts, plans, ticks = [], [], []
    for name in WORLDS:
        for seed in range(seeds):
            spec = worldfile.load(ROOT / "worlds" / f"{name}.toml",
                                  {"sonar.noise": True, "odometry.noise": True})
            sim = Simulation(spec, seed, "fused")
            ctrl, planner_update = sim.controller, None
            inner_act = ctrl.act

            def timed_act(obs, inner_act=inner_act):
                t0 = time.perf_counter()
                a = inner_act(obs)
                acts.append(time.perf_counter() - t0)
                return a

            ctrl.act = timed_act
            while sim.end_reason is None:
                if planner_update is None and getattr(ctrl, "planner", None) is not None:
                    planner = ctrl.planner
                    planner_update = planner.update

                    def timed_update(obs, s, planner_update=planner_update):
                        t0 = time.perf_counter()
                        path, events = planner_update(obs, s)
                        if path is not None:
                            plans.append(time.perf_counter() - t0)
                        return path, events

                    planner.update = timed_update
                t0 = time.perf_counter()
                sim.tick()
                ticks.append(time.perf_counter() - t0)
    a, p, t = np.array(acts), np.array(plans), np.array(ticks)
    out = {"act_median_ms": 1e3 * np.median(a), "act_mean_ms": 1e3 * a.mean(),
           "act_p99_ms": 1e3 * np.percentile(a, 99),
           "share_of_tick": a.sum() / t.sum(), "plans": len(p),
           "plan_median_ms": 1e3 * np.median(p), "plan_max_ms": 1e3 * p.max()}
    print("== controller (fused, full noise, paper worlds) ==")
    print(f"  act() median {out['act_median_ms']:.3f} ms, mean {out['act_mean_ms']:.3f} ms "
          f"(the planning ticks included), p99 {out['act_p99_ms']:.3f} ms; "
          f"{out['share_of_tick']:.0%} of the tick")
    print(f"  {out['plans']} plans: median {out['plan_median_ms']:.2f} ms, "
          f"worst {out['plan_max_ms']:.2f} ms   (target < 5 ms)")
    return out


if __name__ == "__main__":
    from timing import no_options  # tools/ is on the path of a script run from it

    no_options(__doc__)
    bench_controller()
