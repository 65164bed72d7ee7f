"""Pictures of a telemetry check, like paper 001's Figs. 2-7: the arguments, y(t) with its
window, and the arguments after screening."""

import numpy as np

from boresight.report.frames import _pyplot, save_figure


def plot_check(result, time, path, title: str | None = None) -> None:
    """Draw one check: its arguments with the flagged samples marked, its characteristic
    function with the tolerance window, and the arguments that remain valid.

    ``result`` is a :class:`~boresight.telemetry.screen.CheckResult`; ``time`` the sample
    times (the sample index when None).
    """
    plt = _pyplot()
    check = result.check
    n = len(result.flags)
    t = np.arange(n) if time is None else np.asarray(time, dtype=np.float64)
    figure, axes = plt.subplots(3, 1, figsize=(10, 8), dpi=110, sharex=True)
    flagged = result.flags
    y = result.y if result.y.ndim == 2 else result.y[:, None]
    for name, values in result.before.items():
        line, = axes[0].plot(t, values, lw=0.7, label=name)
        axes[0].plot(t[flagged], values[flagged], "x", color="#d62728", ms=4)
        axes[2].plot(t, result.after[name], lw=0.7, color=line.get_color(), label=name)
    axes[0].legend(loc="upper right", fontsize=8, ncol=min(len(result.before), 5))
    axes[0].set_title(title or f"{check.name}: {check.function} of {', '.join(check.arguments)}")
    axes[1].plot(t, y, lw=0.7)
    axes[1].plot(t[flagged], y[flagged, 0], "x", color="#d62728", ms=4,
                 label=f"flagged ({int(flagged.sum())})")
    tolerances = ([] if result.tolerance is None
                  else np.asarray(result.tolerance, dtype=np.float64).ravel().tolist())
    expected = result.expected
    if expected is not None and (check.filter in (None, "window")):
        for tolerance in sorted(set(tolerances))[-1:]:  # the widest window, if several
            if tolerance:
                for edge in (expected - tolerance, expected + tolerance):
                    axes[1].axhline(edge, color="#2ca02c", lw=0.8, ls="--")
    axes[1].set_ylabel("y(t)")
    axes[1].legend(loc="upper right", fontsize=8)
    axes[0].set_ylabel("arguments")
    axes[2].set_ylabel("after screening")
    axes[2].set_xlabel("sample" if time is None else "time, s")
    figure.tight_layout()
    save_figure(figure, path)
    plt.close(figure)
