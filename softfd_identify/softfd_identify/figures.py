"""PNG figures of the identification, as in the paper: singular values (Fig. 4), x_hat and x_check
against x_r (Figs. 5-6), weight-norm convergence, and a model's prediction against held-out data."""

from __future__ import annotations

import numpy as np


def _pyplot():
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def singular_values(basis, path) -> None:
    """Fig. 4: normalised singular values of S_q and S_v, the kept modes marked."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 4), constrained_layout=True)
    for sigma, r, label in ((basis.sigma_q, basis.r_q, 'positions $S_q$'),
                            (basis.sigma_v, basis.r - basis.r_q, 'velocities $S_v$')):
        k = np.arange(1, len(sigma) + 1)
        line, = ax.semilogy(k, sigma / sigma[0], '.-', label=f'{label} (kept {r})')
        ax.semilogy(k[:r], sigma[:r] / sigma[0], 'o', mfc='none', color=line.get_color())
    ax.set_xlim(0, min(40, max(len(basis.sigma_q), len(basis.sigma_v))) + 1)
    ax.set_xlabel('index $k$')
    ax.set_ylabel(r'$\sigma_k / \sigma_1$')
    ax.set_title('POD singular values (paper Fig. 4)')
    ax.grid(True, which='both', alpha=0.3)
    ax.legend()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def tracking(t, reference, estimate, path, title: str, ref_label: str, est_label: str) -> None:
    """Figs. 5-6: each state component of ``estimate`` against ``reference`` (both (k, r))."""
    plt = _pyplot()
    r = reference.shape[1]
    fig, axes = plt.subplots(r, 1, figsize=(8, 1.5 * r + 1), sharex=True, constrained_layout=True)
    for i, ax in enumerate(np.atleast_1d(axes)):
        ax.plot(t, reference[:, i], 'k-', lw=1.2, label=ref_label)
        ax.plot(t, estimate[:, i], 'r--', lw=1.0, label=est_label)
        ax.set_ylabel(f'$x_{{r,{i + 1}}}$')
        ax.grid(True, alpha=0.3)
    np.atleast_1d(axes)[0].legend(loc='upper right', ncol=2)
    np.atleast_1d(axes)[-1].set_xlabel('t (s)')
    fig.suptitle(title)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def weight_norms(t, W1_norm, W2_norm, averaging_from: float, path) -> None:
    """Convergence of |W1_hat| and |W2_hat| over training time, the averaging window of eq. (16) shaded."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 3.5), constrained_layout=True)
    ax.plot(t, W1_norm, label=r'$\|\hat W_1\|_F$')
    ax.plot(t, W2_norm, label=r'$\|\hat W_2\|_F$')
    ax.axvspan(averaging_from, t[-1] if len(t) else averaging_from, color='0.85', label='averaging window (16)')
    ax.set_xlabel('training time (s)')
    ax.set_ylabel('Frobenius norm')
    ax.set_title('NN weight convergence')
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.savefig(path, dpi=120)
    plt.close(fig)


OUTPUT_LABELS = ('x (m)', 'y (m)', 'z (m)', 'vx (m/s)', 'vy (m/s)', 'vz (m/s)')


def outputs(t, y, y_model, path, title: str, model_label: str = r'$\bar y$') -> None:
    """Six output channels: measured y against a model's output (k, 6)."""
    plt = _pyplot()
    fig, axes = plt.subplots(3, 2, figsize=(10, 7), sharex=True, constrained_layout=True)
    for i, ax in enumerate(axes.T.ravel()):
        ax.plot(t, y[:, i], 'k-', lw=1.0, label='y (measured)')
        ax.plot(t, y_model[:, i], 'r--', lw=1.0, label=model_label)
        ax.set_ylabel(OUTPUT_LABELS[i])
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(loc='upper right')
    for ax in axes[-1]:
        ax.set_xlabel('t (s)')
    fig.suptitle(title)
    fig.savefig(path, dpi=110)
    plt.close(fig)
