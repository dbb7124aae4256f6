#!/usr/bin/env python3
"""pymoo's NSGA-II on ZDT1 with dyret's operators, one JSON line per seed.

The operators are those of `cargo run --release --example zdt -- --problem zdt1 --n-var 30
--pop 100 --evaluations 25000 --sigma 0.1666667 --gene-prob 0.0333333 --bounds clamp`: uniform
initial population, binary tournaments on rank and crowding, no crossover, Gaussian mutation
with sigma 1/6 on each gene with probability 1/30, clamped at the bounds, (mu + lambda) survival
by rank and crowding, 250 generations of 100. pymoo removes duplicate offspring (its default).

    pip install pymoo
    python3 scripts/zdt1-pymoo.py --seeds 1-25
"""
import argparse
import json

import numpy as np
from pymoo.algorithms.moo.nsga2 import NSGA2
from pymoo.core.mutation import Mutation
from pymoo.indicators.hv import HV
from pymoo.core.crossover import Crossover
from pymoo.optimize import minimize
from pymoo.problems import get_problem


class Copy(Crossover):
    """No crossover: each child starts as a copy of its one tournament winner. (pymoo's
    NoCrossover hands back the parents' own objects, which its duplicate check then removes.)"""

    def __init__(self):
        super().__init__(1, 1, prob=1.0)

    def _do(self, problem, X, **kwargs):
        return X.copy()


class ClampedGaussian(Mutation):
    """Each gene with probability `gene_prob` moves by N(0, sigma), then is clamped to [0, 1]."""

    def __init__(self, sigma, gene_prob):
        super().__init__()
        self.sigma = sigma
        self.gene_prob = gene_prob

    def _do(self, problem, X, random_state=None, **kwargs):
        X = X.astype(float)
        mutate = random_state.random(X.shape) < self.gene_prob
        Xp = X.copy()
        Xp[mutate] = random_state.normal(X[mutate], self.sigma)
        return np.clip(Xp, problem.xl, problem.xu)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", default="1-25")
    ap.add_argument("--pop", type=int, default=100)
    ap.add_argument("--evaluations", type=int, default=25000)
    ap.add_argument("--sigma", type=float, default=1 / 6)
    ap.add_argument("--gene-prob", type=float, default=1 / 30)
    args = ap.parse_args()
    lo, hi = (int(x) for x in args.seeds.split("-"))
    problem = get_problem("zdt1", n_var=30)
    hv = HV(ref_point=np.array([1.1, 1.1]))
    for seed in range(lo, hi + 1):
        algorithm = NSGA2(
            pop_size=args.pop,
            crossover=Copy(),
            mutation=ClampedGaussian(args.sigma, args.gene_prob),
        )
        res = minimize(problem, algorithm, ("n_gen", args.evaluations // args.pop),
                       seed=seed, verbose=False)
        print(json.dumps({"seed": seed, "evaluations": int(res.algorithm.evaluator.n_eval),
                          "front_size": int(len(res.F)), "hypervolume": float(hv(res.F))}),
              flush=True)


if __name__ == "__main__":
    main()
