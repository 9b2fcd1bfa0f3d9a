"""Components, one file each, registered by name in `registry.py`.

Contracts (docs/design.md section 1; B batch, T frames, P = grid*grid patches row-major, T' = T-1):
- encoder   frames (B,T,3,H,W) uint8 -> f (B,T,P,D); frozen
- processor f (B,T,P,D) -> f' (B,T,P,D); causal in time
- adapter   f (B,T,P,D) -> s (B,T,P,ds)
- idm       (s_prev, s_next) each (B,T',P,ds) -> z (B,T',dz)
- bottleneck z (B,T',dz) -> (z', aux loss scalar)
- fdm       (s (B,T',P,ds), z (B,T',dz)) -> residual ds_hat (B,T',P,ds); causal in time
- decoder   (s_hat (B,T',P,ds), f_first (B,P,D)) -> f_hat (B,T',P,D)

Each component is `Cls(cfg, dims)`: its own typed dataclass config and the shared `registry.Dims`.
Importing this package registers every component.
"""
from components import adapter, bottleneck, decoder, encoder, fdm, idm, processor  # noqa: F401
