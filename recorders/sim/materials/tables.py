"""What the material benchmark is made of: the classes, the interactions and each material's physics.

Units: frequencies Hz, T60 s, lambda m, stiffness relative to the foam pad (k_pad = 1). Levels are in
full-scale units per newton before the AGC; they were tuned on spectrograms and with the benchmark
classifier (a small log-Mel CNN, see the package docstring).
"""
from __future__ import annotations

from typing import Any


MATERIALS: list[str] = [
    "plastic_lid", "glass_cup", "ceramic_mug", "steel_tumbler", "wooden_table",
    "leather_case", "plush_toy", "notebook", "human_skin", "blank",
]
INTERACTIONS: tuple[str, ...] = ("tap", "knock", "slow_press", "drag")
RIGID_MATERIALS: tuple[str, ...] = ("plastic_lid", "glass_cup", "ceramic_mug",
                                    "steel_tumbler", "wooden_table")
COMPLIANT_MATERIALS: tuple[str, ...] = ("leather_case", "plush_toy", "notebook",
                                        "human_skin")


# One "mode group": f0 range (log-uniform), ratio list, ratio jitter (relative
# std), T60 at f0 range, damping exponent p, amplitude slope vs ratio, group
# gain, and whether modes come as split doublets (shells).
_G = dict

RIGID: dict[str, dict[str, Any]] = {
    "glass_cup": dict(
        # Thin cylindrical shell: (n=2..6) circumferential modes, ratio series
        # close to n(n^2-1)/sqrt(n^2+1) normalised; glass has tiny loss factor
        # so even the upper modes ring for a second -> bell-like.
        k_obj=30.0, fill=(0.78, 1.0), g_air=0.45, gain=1.0,
        groups=[_G(f0=(1600.0, 2600.0), ratios=[1.0, 2.78, 5.30, 8.60, 12.7],
                   jitter=0.02, t60=(0.9, 2.0), p=0.35, slope=-0.15, gain=1.0,
                   doublet=(0.002, 0.008))],
        squeak=0.55,
    ),
    "steel_tumbler": dict(
        # Steel shell, thicker and larger: lower fundamental, dense bright
        # series (amplitude rising with frequency), plus axial (m=2) modes.
        k_obj=50.0, fill=(0.85, 1.0), g_air=0.5, gain=0.35,
        groups=[_G(f0=(450.0, 700.0), ratios=[1.0, 2.7, 5.15, 8.3, 12.2, 16.8],
                   jitter=0.02, t60=(1.1, 2.4), p=0.25, slope=0.25, gain=1.0,
                   doublet=(0.001, 0.005)),
                _G(f0=(450.0, 700.0), ratios=[1.62, 4.05, 7.1],
                   jitter=0.03, t60=(0.6, 1.2), p=0.3, slope=0.0, gain=0.3,
                   doublet=None)],
        squeak=0.5,
    ),
    "ceramic_mug": dict(
        # Thick-walled stoneware: shell series compressed (thick wall), a
        # handle-related mode, moderate damping (glaze/porosity).
        k_obj=30.0, fill=(0.85, 1.0), g_air=0.35, gain=0.9,
        groups=[_G(f0=(850.0, 1300.0), ratios=[1.0, 2.5, 4.45, 6.8],
                   jitter=0.025, t60=(0.18, 0.45), p=0.6, slope=-0.2, gain=1.0,
                   doublet=(0.003, 0.012)),
                _G(f0=(850.0, 1300.0), ratios=[1.45], jitter=0.05,
                   t60=(0.08, 0.2), p=0.5, slope=0.0, gain=0.5, doublet=None)],
        squeak=0.4,
    ),
    "plastic_lid": dict(
        # Clamped circular polymer plate: Bessel-root ratios, high internal
        # loss -> low Q; harder surface than the compliant objects, and a
        # polymer surface that squeaks under the foam when dragged.
        k_obj=15.0, fill=(0.85, 1.15), g_air=0.3, gain=0.35,
        groups=[_G(f0=(360.0, 650.0), ratios=[1.0, 2.09, 3.43, 3.91, 5.98, 6.7],
                   jitter=0.04, t60=(0.1, 0.22), p=0.5, slope=0.0, gain=1.0,
                   doublet=None)],
        squeak=0.6,
    ),
    "wooden_table": dict(
        # Large orthotropic plate: low heavily damped panel modes; near a leg
        # or edge the local stiffness brings in higher modes (600-1500 Hz)
        # whose weight depends on where the pad lands ("local" group).
        k_obj=12.0, fill=(0.85, 1.15), g_air=0.2, gain=0.25,
        groups=[_G(f0=(80.0, 170.0), ratios=[1.0, 1.8, 2.9, 4.1, 5.6, 7.3],
                   jitter=0.06, t60=(0.07, 0.18), p=0.8, slope=-0.2, gain=1.0,
                   doublet=None),
                _G(f0=(650.0, 1350.0), ratios=[1.0, 1.9, 2.75], jitter=0.05,
                   t60=(0.04, 0.14), p=0.7, slope=-0.3, gain=0.7, doublet=None)],
        # impact site: mostly mid-panel (panel modes dominate); sometimes
        # near a leg / edge (panel modes suppressed, stiff local modes ring
        # longer) where it sounds like a thick ceramic or plastic body
        variants=dict(panel=(0.82, dict(panel_weight=(0.7, 1.3), local_weight=(0.1, 0.6),
                                        local_t60_mult=(1.0, 1.0))),
                      leg=(0.18, dict(panel_weight=(0.12, 0.4), local_weight=(1.0, 1.8),
                                      local_t60_mult=(1.4, 2.2)))),
        squeak=0.1,
    ),
}

COMPLIANT: dict[str, dict[str, Any]] = {
    "leather_case": dict(
        # Leather over a stiff-ish case: hollow box modes, low Q.
        k_obj=0.8, g_air=0.08, gain=0.6,
        groups=[_G(f0=(200.0, 380.0), ratios=[1.0, 2.3, 4.1], jitter=0.06,
                   t60=(0.02, 0.05), p=0.5, slope=-0.5, gain=1.0, doublet=None)],
    ),
    "notebook": dict(
        # Cardboard cover over a page stack: very damped bending modes.
        k_obj=1.2, g_air=0.08, gain=0.6,
        groups=[_G(f0=(100.0, 220.0), ratios=[1.0, 2.1, 3.6], jitter=0.07,
                   t60=(0.02, 0.05), p=0.5, slope=-0.5, gain=1.0, doublet=None)],
    ),
    "plush_toy": dict(
        # Stuffing: a single mushy low resonance.
        k_obj=0.12, g_air=0.04, gain=0.6,
        groups=[_G(f0=(80.0, 200.0), ratios=[1.0, 1.9], jitter=0.08,
                   t60=(0.012, 0.03), p=0.5, slope=-0.8, gain=1.0, doublet=None)],
    ),
    "human_skin": dict(
        # Soft tissue over bone: very low, very damped.
        k_obj=0.15, g_air=0.02, gain=2.5,
        groups=[_G(f0=(30.0, 70.0), ratios=[1.0, 2.2], jitter=0.08,
                   t60=(0.01, 0.025), p=0.5, slope=-0.8, gain=1.0, doublet=None)],
    ),
}

# Surface texture / friction parameters (channel C and its structural share).
#   lam: dominant texture wavelength range (m) -> peak at v / lam
#   beta: roll-off exponent of the amplitude spectrum above the peak
#   hf: high-frequency cut (Hz) of the interface noise (material damping)
#   level: friction noise amplitude per N at v_ref; gamma: speed exponent
#   k_struct: share of friction force entering the object's modes
TEXTURE: dict[str, dict[str, Any]] = {
    "glass_cup":     dict(lam=(2e-4, 8e-4), beta=1.2, hf=(6000, 9000), level=0.012, gamma=0.8, k_struct=12.0),
    "steel_tumbler": dict(lam=(2e-4, 8e-4), beta=1.2, hf=(6000, 9000), level=0.012, gamma=0.8, k_struct=25.0),
    "ceramic_mug":   dict(lam=(3e-4, 1e-3), beta=1.1, hf=(5000, 8000), level=0.015, gamma=0.8, k_struct=12.0),
    "plastic_lid":   dict(lam=(1e-4, 4e-4), beta=1.0, hf=(4000, 7000), level=0.020, gamma=0.8, k_struct=8.0),
    "wooden_table":  dict(lam=(5e-4, 2e-3), beta=0.9, hf=(3000, 6000), level=0.012, gamma=0.9, k_struct=8.0),
    "leather_case":  dict(lam=(3e-4, 1.2e-3), beta=1.0, hf=(2500, 5000), level=0.012, gamma=0.9, k_struct=0.4),
    "notebook":      dict(lam=(5e-5, 2.5e-4), beta=0.8, hf=(4000, 8000), level=0.012, gamma=0.9, k_struct=0.3),
    "plush_toy":     dict(lam=(3e-4, 1.5e-3), beta=0.9, hf=(3500, 7000), level=0.008, gamma=0.8, k_struct=0.2),
    "human_skin":    dict(lam=(4e-4, 1e-3), beta=1.6, hf=(500, 900),   level=0.04,  gamma=0.9, k_struct=0.3),
}

# Discrete texture events (channel B).  kind: 'creak' (stick-slip pulse train),
# 'tick' (Poisson clicks per travelled distance), 'fibre' (dense micro-clicks).
# Each is a list: a material may have several mechanisms with a probability of
# being active in a take.
EVENTS: dict[str, list[dict[str, Any]]] = {
    "leather_case": [dict(kind="creak", prob=1.0, d_slip=(0.8e-3, 3e-3), res=(700.0, 1800.0),
                          q=(6.0, 14.0), level=(0.03, 0.1)),
                     # stitching seams / case edges
                     dict(kind="tick", prob=0.2, spacing=(3e-3, 1e-2), res=(1500.0, 3500.0),
                          q=(1.5, 3.0), level=(0.05, 0.15))],
    "notebook": [dict(kind="tick", prob=0.95, spacing=(1.5e-3, 6e-3), res=(2000.0, 4500.0),
                      q=(1.5, 3.0), level=(0.08, 0.3)),
                 dict(kind="creak", prob=0.2, d_slip=(1.5e-3, 4e-3), res=(600.0, 1400.0),
                      q=(4.0, 9.0), level=(0.02, 0.08))],
    "plush_toy": [dict(kind="fibre", prob=1.0, rate=(400.0, 2500.0), res=(3000.0, 7000.0),
                       q=(1.0, 2.0), level=(0.05, 0.15)),
                  dict(kind="creak", prob=0.35, d_slip=(1e-3, 3e-3), res=(700.0, 1800.0),
                       q=(4.0, 10.0), level=(0.02, 0.1)),
                  dict(kind="tick", prob=0.08, spacing=(2e-3, 8e-3), res=(1800.0, 4000.0),
                       q=(1.5, 3.0), level=(0.04, 0.15))],
    "human_skin": [dict(kind="creak", prob=0.35, d_slip=(2e-3, 6e-3), res=(150.0, 400.0),
                        q=(1.5, 3.0), level=(0.02, 0.06))],
}
