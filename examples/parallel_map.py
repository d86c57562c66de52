"""A θ_rms(α, Ω) map (the paper's Fig. 5 panel at load 0.6) computed in parallel with hbcore.response_map.

Every row (one duty ratio α) is a warm-started frequency sweep; rows run in a process pool (or,
with ``--dask``, on a local Dask cluster: the same call runs on a real cluster when you pass
``Client("tcp://scheduler:8786").get_executor()``).  The row builder is a module-level
function taking a float, so it pickles; the System itself is built inside the worker.

    python examples/parallel_map.py                 # 21 α × 120 Ω, 2 processes
    python examples/parallel_map.py --dask          # same through distributed.LocalCluster
    python examples/parallel_map.py --out map.png
"""

import argparse
import os

import numpy as np

import hbcore


def build_row(alpha):
    """The torsional oscillator under a PWM load of duty ratio ``alpha`` (runs in the worker)."""
    from hbcore_coulomb_pwm import loads, model

    return model.torsional_oscillator(loads.FourierLoad.pwm(0.6, float(alpha), 0.0, 50), friction="exact")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dask", action="store_true", help="run the rows on a local Dask cluster")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "output", "parallel_map.png"))
    args = ap.parse_args(argv)
    alphas = np.linspace(0.0, 1.0, 21)
    omegas = np.linspace(0.1, 2.0, 120)
    basis = hbcore.FourierBasis(50)
    if args.dask:
        from distributed import Client, LocalCluster

        with LocalCluster(n_workers=args.workers, threads_per_worker=1, dashboard_address=None) as cluster, \
                Client(cluster) as client:
            m = hbcore.response_map(build_row, alphas, omegas, basis, executor=client.get_executor())
    else:
        m = hbcore.response_map(build_row, alphas, omegas, basis, executor="process", max_workers=args.workers)
    print(m)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    cs = ax.contourf(m.omega, alphas, m.rms, levels=24, cmap="viridis")
    fig.colorbar(cs, ax=ax, label="θ_rms")
    ax.set(xlabel="Ω", ylabel="α", title="θ_rms(α, Ω), load 0.6, exact friction, Nh = 50")
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    hbcore.write_figure(args.out, fig, dpi=120)
    print(f"wrote {args.out}")
    return m


if __name__ == "__main__":
    main()
