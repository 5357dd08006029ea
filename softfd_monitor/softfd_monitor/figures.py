"""PNG figures of fault detection (paper Figs. 10 and 12-14): FD signals against thresholds, onsets and
detections marked; the observer output against the measurement."""

from __future__ import annotations

import numpy as np

CHANNELS = ('x (m)', 'y (m)', 'z (m)', 'vx (m/s)', 'vy (m/s)', 'vz (m/s)')


def residuals(status: dict, result: dict, path, title: str) -> None:
    """status: t (k,), residual (k, 6), threshold (k, 6), state (k,); result: a scenario result."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(3, 2, figsize=(11, 7.5), sharex=True, constrained_layout=True)
    t = status['t']
    warm = t[status['state'] == 0]
    for i, ax in enumerate(axes.T.ravel()):
        ax.plot(t, status['residual'][:, i], 'b-', lw=1.0, label=r'$\|\bar y_i - y_i\|_1$')
        threshold = status['threshold'][-1, i] if len(t) else np.inf
        if np.isfinite(threshold):
            ax.axhline(threshold, color='r', ls='--', lw=1.0, label=r'threshold $\bar\rho_i$')
        if len(warm):
            ax.axvspan(warm.min(), warm.max(), color='0.9', label='warm-up')
        for f in result['faults']:
            ax.axvline(f['onset'], color='k', ls=':', lw=1.2, label='fault onset')
            if f['detected_at'] is not None:
                ax.axvline(f['detected_at'], color='m', lw=1.2, label='detection $t_d$')
        for t_false in result['false_alarms']:
            ax.axvline(t_false, color='orange', lw=1.2, label='false alarm')
        ax.set_ylabel(CHANNELS[i])
        ax.grid(True, alpha=0.3)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    unique = dict(zip(labels, handles))
    fig.legend(unique.values(), unique.keys(), loc='lower center', ncol=len(unique), bbox_to_anchor=(0.5, -0.04))
    for ax in axes[-1]:
        ax.set_xlabel('sim time (s)')
    delays = ', '.join(f'{f["type"]}: ' + ('missed' if f['delay'] is None else f'{f["delay"]:.2f} s')
                       for f in result['faults']) or 'healthy run'
    fig.suptitle(f'{title}: FD signals ({delays}; false alarms {len(result["false_alarms"])})')
    fig.savefig(path, dpi=110, bbox_inches='tight')
    plt.close(fig)
