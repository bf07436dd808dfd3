"""Plot a gait like the paper's Figs. 9-27, or the model's maps alone.

One PNG per gait: the gait over the three height functions and the three gamma functions, rho(t),
the geometric and dynamic phases over time, and the body and global motion with the board drawn to
scale at the start and the end. With --maps and no gait: height, gamma and discriminant maps.

Examples:
  plot_gait --gait KD_VS_1 -o kd_vs_1.png
  plot_gait --maps --system os -o os_maps.png
"""
import argparse

import matplotlib
import numpy as np

from ..mechanics import simulate
from ..mechanics.maps import model_maps
from . import cli

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402  (after choosing the non-interactive backend)

COORDINATES = ('x', 'y', r'\theta')


def board_outline(model, pose, r):
    """Polylines (in the global frame) of the board at ``pose`` with joint angles ``r``, to scale.

    Returns (links, wheels): lists of (2, k) arrays."""
    p = model.params
    H = p['H']
    R = p.get('R', 0.6 * H)             # the OS has no outer links: draw short wheel trucks
    x, y, th = pose
    c, s = np.cos(th), np.sin(th)

    def world(points):
        points = np.asarray(points, dtype=float).T
        return np.array([x + c * points[0] - s * points[1], y + s * points[0] + c * points[1]])

    if model.system == 'vis':
        end1 = (H + R * np.cos(r[0]), R * np.sin(r[0]))
        end2 = (-H - R * np.cos(r[1]), -R * np.sin(r[1]))
        links = [world([end2, (-H, 0), (H, 0), end1])]
        wheel_at = [(end1, r[0]), (end2, r[1])]
    else:
        links = [world([(-H, 0), (H, 0)])]
        wheel_at = [((H, 0), r[0]), ((-H, 0), -r[0])]
    half = 0.25 * R
    wheels = [world([(px - half * np.cos(a), py - half * np.sin(a)),
                     (px + half * np.cos(a), py + half * np.sin(a))]) for (px, py), a in wheel_at]
    return links, wheels


def _draw_board(ax, model, pose, r, colour):
    links, wheels = board_outline(model, pose, r)
    for line in links:
        ax.plot(*line, '-', color=colour, lw=1.5)
    for line in wheels:
        ax.plot(*line, '-', color=colour, lw=4, solid_capstyle='butt')


def _map_panel(ax, maps, values, title, gait_r=None, signed=True):
    """A map with a symmetric diverging scale clipped at the 98th percentile (the functions blow up
    near the singular set), or a sequential one for unsigned quantities."""
    finite = values[np.isfinite(values)]
    limit = np.percentile(np.abs(finite), 98) if finite.size else 1.0
    extent = (maps.phi1[0], maps.phi1[-1], maps.phi2[0], maps.phi2[-1])
    cmap = plt.get_cmap('RdBu_r' if signed else 'viridis').copy()
    cmap.set_bad('0.6')                 # singular points: grey, never a made-up colour
    scale = dict(vmin=-limit, vmax=limit) if signed else {}
    image = ax.imshow(np.ma.masked_invalid(values), origin='lower', extent=extent, cmap=cmap,
                      aspect='auto', **scale)
    if gait_r is not None:
        ax.plot(gait_r[:, 0], gait_r[:, 1], 'k-', lw=1.5)
        ax.annotate('', xy=gait_r[len(gait_r) // 8], xytext=gait_r[len(gait_r) // 8 - 2],
                    arrowprops=dict(arrowstyle='->', color='k'))
    ax.set_title(title, fontsize=9)
    ax.set_xlabel(r'$\phi_1$ [rad]', fontsize=8)
    ax.set_ylabel(r'$\phi_2$ [rad]', fontsize=8)
    plt.colorbar(image, ax=ax, fraction=0.046)


def _map_range(r, pad=0.4):
    lo, hi = r.min(axis=0) - pad, r.max(axis=0) + pad
    return (lo[0], hi[0]), (lo[1], hi[1])


def plot_gait(model, gait, path, cycles=1.0, grid=161):
    """Write the figure of one gait; returns the simulation result."""
    res = simulate(model, gait, cycles=cycles)
    dense = res.at(np.linspace(res.t[0], res.t[-1], 600))
    maps = model_maps(model, *_map_range(dense['r']), n=grid)
    fig, axes = plt.subplots(3, 3, figsize=(15, 13))
    for i in range(3):
        _map_panel(axes[0, i], maps, maps.F[..., i], f'height function $F_{{{COORDINATES[i]}}}$',
                   dense['r'])
        _map_panel(axes[1, i], maps, maps.G[..., i], f'gamma function $G_{{{COORDINATES[i]}}}$',
                   dense['r'])
    ax = axes[2, 0]
    ax.plot(dense['t'], dense['rho'], 'k-')
    ax.set_title(r'scaled momentum $\rho(t)$', fontsize=9)
    ax.set_xlabel('t [s]')
    ax = axes[2, 1]
    for i, colour in enumerate('rgb'):
        ax.plot(dense['t'], dense['geometric'][:, i], '-', color=colour,
                label=f'geometric ${COORDINATES[i]}$')
        ax.plot(dense['t'], dense['dynamic'][:, i], '--', color=colour,
                label=f'dynamic ${COORDINATES[i]}$')
    ax.set_title('geometric and dynamic phases (body frame)', fontsize=9)
    ax.set_xlabel('t [s]')
    ax.legend(fontsize=7, ncol=2)
    ax = axes[2, 2]
    ax.plot(dense['pose'][:, 0], dense['pose'][:, 1], 'k-', label='global (x, y)')
    ax.plot(dense['zeta'][:, 0], dense['zeta'][:, 1], 'k:', label=r'body $\zeta$')
    _draw_board(ax, model, res.pose[0], res.r[0], 'tab:blue')
    _draw_board(ax, model, res.pose[-1], res.r[-1], 'tab:red')
    ax.set_aspect('equal', adjustable='datalim')
    x, y, th = res.final_pose
    ax.set_title(f'motion: start (blue), end (red)\nfinal x={x:+.4f} m, y={y:+.4f} m, '
                 f'theta={th:+.4f} rad', fontsize=9)
    ax.legend(fontsize=7)
    params = ', '.join(f'{k}={v:g}' for k, v in model.params.items())
    fig.suptitle(f'{gait.name} on {model.system.upper()} ({params}), {cycles:g} cycle(s) of '
                 f'{gait.period:.4g} s', fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return res


def plot_maps(model, path, grid=201, extent=np.pi):
    """Write the height, gamma and discriminant maps of a model over [-extent, extent]^2."""
    maps = model_maps(model, (-extent, extent), (-extent, extent), n=grid)
    fig, axes = plt.subplots(3, 3, figsize=(15, 13))
    for i in range(3):
        _map_panel(axes[0, i], maps, maps.F[..., i], f'height function $F_{{{COORDINATES[i]}}}$')
        _map_panel(axes[1, i], maps, maps.G[..., i], f'gamma function $G_{{{COORDINATES[i]}}}$')
    _map_panel(axes[2, 0], maps, np.sign(maps.discriminant),
               r'sign of the discriminant of $\Sigma$ (+: two $\dot\rho = 0$ directions)')
    _map_panel(axes[2, 1], maps, np.log10(maps.margin + 1e-16) * np.where(maps.singular, np.nan, 1),
               'log10 distance to the singular set (grey: singular)', signed=False)
    axes[2, 2].axis('off')
    params = ', '.join(f'{k}={v:g}' for k, v in model.params.items())
    fig.suptitle(f'{model.system.upper()} maps ({params})', fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv=None):
    parser = argparse.ArgumentParser(prog='plot_gait', description=__doc__,
                                     formatter_class=cli.Formatter)
    cli.add_model_arguments(parser)
    cli.add_gait_arguments(parser, required=False)
    parser.add_argument('--maps', action='store_true', help='plot the maps alone (no gait)')
    parser.add_argument('--cycles', type=float, default=1.0, help='number of gait periods')
    parser.add_argument('--grid', type=int, default=161, help='map resolution per axis')
    parser.add_argument('-o', '--output', help='PNG file (default: <gait>.png or <system>_maps.png)')
    args = parser.parse_args(argv)

    def work():
        model, gait = cli.model_from_arguments(args), cli.gait_from_arguments(args)
        if gait is None or args.maps:
            path = args.output or f'{model.system}_maps.png'
            plot_maps(model, path, grid=args.grid)
        else:
            path = args.output or f'{gait.name}.png'
            plot_gait(model, gait, path, cycles=args.cycles, grid=args.grid)
        print(path)
    return cli.run(work)


if __name__ == '__main__':
    main()
