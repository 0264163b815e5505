"""Figures of the paper's studies, written to files.

They are built on ``matplotlib.figure.Figure`` directly, without pyplot: importing this
module (or the package) never changes the user's matplotlib backend, and no window
opens when a study writes its PNG.
"""
import numpy as np
from matplotlib.figure import Figure

__all__ = ["figure", "plot_closed_loops", "plot_fig9", "plot_sweep", "save"]


def figure(nrows=1, ncols=1, **kwargs):
    """A (figure, axes) pair like ``pyplot.subplots``, detached from pyplot.

    Parameters
    ----------
    nrows, ncols : int, default 1
    **kwargs
        ``figsize`` and the keywords of ``Figure.subplots``.
    """
    fig = Figure(figsize=kwargs.pop("figsize", None))
    return fig, fig.subplots(nrows, ncols, **kwargs)

COLORS = {"NMPC-SF": "0.45", "SU": "tab:red", "SI": "tab:orange", "SE": "tab:blue",
          "SE-paper": "tab:cyan"}


def save(fig, path):
    """Write `fig` to `path` (PNG) with a tight layout.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    path : path-like
    """
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def plot_closed_loops(results, path, title=""):
    """Figure 14 style: levels with set points, controller outputs, valve positions.

    Parameters
    ----------
    results : dict of str to ClosedLoopResponse
        One run per controller name.
    path : path-like
        PNG file.
    title : str, optional
    """
    names = list(results)
    fig, ax = figure(3, 2, figsize=(11, 8), sharex=True)
    for name in names:
        r = results[name]
        kw = dict(color=COLORS.get(name), label=name, lw=1.2)
        for j in range(2):
            ax[0, j].plot(r.time, r.outputs[j], **kw)
            ax[1, j].plot(r.time, r.inputs[j], **kw)
            ax[2, j].plot(r.time, r.chi[j], **kw)
    r = results[names[0]]
    for j in range(2):
        ax[0, j].plot(r.time, r.y_sp[j], "k--", lw=1, label="set point")
        ax[0, j].set_ylabel(f"level y{j + 1} [cm]")
        ax[1, j].set_ylabel(f"controller output u{j + 1} [%]")
        ax[2, j].set_ylabel(f"valve position chi{j + 1} [%]")
        ax[2, j].set_xlabel("time [s]")
    ax[0, 0].legend(fontsize=8, ncol=2)
    fig.suptitle(title)
    save(fig, path)


def plot_fig9(t, ut, u, chi, path):
    """Figure 9: the inverse's input u~, its output u and the valve position chi.

    Parameters
    ----------
    t, ut, u, chi : array_like, shape (T,)
        Time, desired position, inverse's output and valve position.
    path : path-like
        PNG file.
    """
    fig, ax = figure(2, 1, figsize=(9, 5.5), sharex=True)
    ax[0].plot(t, ut, "k", lw=1.5, label="u~ (desired position)")
    ax[0].plot(t, chi, "tab:blue", lw=1, label="chi (valve position)")
    ax[0].axvline(1500, color="0.5", ls=":")
    ax[0].set_ylabel("[%]")
    ax[0].legend(fontsize=8)
    ax[1].plot(t, u, "tab:orange", lw=1, label="u = inverse(u~)")
    ax[1].axvline(1500, color="0.5", ls=":")
    ax[1].set_ylabel("controller output [%]")
    ax[1].set_xlabel("time [s]")
    ax[1].legend(fontsize=8)
    fig.suptitle("Stiction inverse, fS = 3, fD = 1.5: exact until 1500 s, then not")
    save(fig, path)


def plot_sweep(x, series, path, xlabel, title, logx=False, paper=None):
    """J_CL against a swept quantity, one line per formulation (with the paper's).

    Parameters
    ----------
    x : array_like
        The swept values.
    series : dict of str to array_like
        J_CL per formulation.
    path : path-like
        PNG file.
    xlabel, title : str
    logx : bool, default False
    paper : dict, optional
        The paper's values per formulation, drawn dashed.
    """
    fig, ax = figure(figsize=(7, 4.2))
    xs = np.arange(len(x)) if logx else np.asarray(x)
    for name, ys in series.items():
        ys = np.asarray(ys)
        if ys.ndim == 2:          # several seeds: mean and spread
            ax.errorbar(xs, ys.mean(1), ys.std(1), color=COLORS.get(name), marker="o",
                        capsize=3, label=f"{name} (ours, mean +- sd)")
        else:
            ax.plot(xs, ys, color=COLORS.get(name), marker="o", label=f"{name} (ours)")
        if paper and name in paper:
            ax.plot(xs, paper[name], color=COLORS.get(name), ls="--", marker="x",
                    label=f"{name} (paper)")
    if logx:
        ax.set_xticks(xs, [f"{v:g}" for v in x])
    ax.set_xlabel(xlabel)
    ax.set_ylabel("J_CL [1e7]")
    ax.set_yscale("log")
    ax.legend(fontsize=8)
    ax.set_title(title)
    save(fig, path)
