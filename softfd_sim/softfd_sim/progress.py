"""Progress bars of simulated time: `tqdm` over simulator steps, shown in sim seconds, its rate a real-time factor."""

from __future__ import annotations

from tqdm import tqdm

BAR = '{l_bar}{bar}| {n:.1f}/{total:.1f} sim s [{elapsed}<{remaining}, {rate_fmt}{postfix}]'


def sim_time_bar(total: float, desc: str, dt: float = 1.0, **kw) -> tqdm:
    """A bar over ``total`` counts of ``dt`` sim s each (steps: dt the step; seconds: dt = 1), on stderr,
    redrawn at most once a second; ``kw`` goes to `tqdm` (``iterable``, ``disable``)."""
    return tqdm(total=total, desc=desc, unit='sim s', unit_scale=dt, mininterval=1.0, bar_format=BAR, **kw)
