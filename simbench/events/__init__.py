"""The DVS pixel model: luminance frames → events (CONTRACTS.md "Events").

    from simbench.events import DVSConfig, EventSimulator, EVENT_DTYPE
    sim = EventSimulator(height, width, DVSConfig.clean(), seed=0)
    ev = sim.feed(frame, t_us)      # EVENT_DTYPE events in (t_prev, t_us], sorted by t

See `simbench.events.simulator` for the model, term by term, and `simbench.events.config` for the presets.
`EVENT_DTYPE` is `chronofuse.io.EVENT_DTYPE` (re-exported).
"""

from chronofuse.io import EVENT_DTYPE
from simbench.events.config import PRESETS, DVSConfig
from simbench.events.simulator import EventSimulator

__all__ = ["EVENT_DTYPE", "DVSConfig", "EventSimulator", "PRESETS"]
