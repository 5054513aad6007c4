"""Physically-motivated synthesis of the MicCheck simulated material benchmark.

A cheap wireless pin microphone (48 kHz / 16 bit, built-in noise suppression
on) is clipped into a robot gripper whose foam pad is the contact surface.  The
gripper taps, knocks, slowly presses or drags the pad on one of nine objects
(or moves in the air: ``blank``).  This module turns a (material, interaction,
rng) triple into a 16-bit take plus ground-truth contact intervals and the
drawn physical parameters.  Everything is numpy only and vectorised; one 4 s
take costs a few tens of milliseconds on one core.

Signal model (all linear filtering is done with FFTs)
=====================================================

1. Motion plan.  The interaction fixes a schedule of contacts: taps and knocks
   are 1..N brief impacts spread over the take (one per slot so that most 1 s
   windows hold one); a slow press is one or two long press-hold-release
   cycles; a drag is one long sliding contact with speed reversals.  The plan
   gives control-rate (sr / 64) curves of normal force F(t), sliding speed
   v(t), contact indicator c(t), motor activity m(t) (robot joint speed) and
   servo load.  Discrete events (slips, ticks, crackle) are placed at sample
   resolution from these rates.  Blank
   takes draw the same plan (the robot performs the motion in the air) but
   produce no contact sound.

2. Excitation at the contact.  Three channels of force-like signals:

   * A -- structural force into the object.  Impacts are Hertzian pulses
     F(t) = F_max sin(pi t / T)^1.5, 0 <= t <= T.  For an impactor of mass m
     hitting with velocity v a contact of stiffness k (F = k d^1.5) Hertz gives
     T ~ (m^2 / (k^2 v))^(1/5) and F_max ~ k^(2/5) (m v^2)^(3/5).  The foam pad
     and the object surface act in series, k_eff^(-2/3) = k_pad^(-2/3) +
     k_obj^(-2/3), so on rigid objects the soft pad dominates and a tap is a
     dull ~2-4 ms push that only excites the low modes.  A knock compresses
     the pad to the bottom: the remaining energy is delivered through the
     stiff backing (k_pad x 40) as a second, sub-millisecond pulse that is
     what excites the high, bright modes.  On compliant objects k_obj itself
     is small, so pulses stay long (5-60 ms) whatever the speed: low thumps.
     Friction during sliding (and micro-slip during pressing) is also fed in
     here with a material-dependent coupling, as are stick-slip "squeak"
     pulses on smooth rigid surfaces and the servo's position-hold jitter
     (a position-controlled servo pressing on an object limit-cycles, making
     periodic micro force steps).
   * B -- discrete texture events, each filtered by a material "event
     resonator": stick-slip creak of leather (quasi-periodic slips at rate
     v / d_slip exciting the grain/hide resonance), page-edge ticks of the
     notebook (Poisson clicks at rate v / edge spacing) and fibre snaps of the
     plush toy (dense micro-clicks -> a granular "fibrous" hiss).
   * C -- direct interface noise heard through the pad without exciting the
     object: friction noise whose spectrum is the surface roughness spectrum
     mapped to time frequency by the sliding speed.  A surface with spatial
     roughness spectrum S(k) slid over at speed v yields temporal frequencies
     f = v k, so the spectrum has a texture peak at v / lambda (lambda = the
     dominant texture wavelength: leather grain, weave, paper fibre, skin
     ridges), a power-law roll-off above it, and a level that grows like
     mu F v^gamma.  It is synthesised frame by frame in the STFT domain from
     that time-varying magnitude spectrum.

3. Object response.  Channel A is convolved with a bank of damped modes
   h(t) = sum_k a_k exp(-6.91 t / T60_k) sin(2 pi f_k t).  Each object has its
   own inharmonic ratio set (thin-shell n(n^2-1)/sqrt(n^2+1)-like series for
   the glass cup and steel tumbler, a thick-walled mug with a handle mode,
   clamped-plate ratios for the plastic lid, low heavily damped plate modes
   plus stiffer "local" modes for the table), T60 falling with frequency
   (T60_k = T60_0 (f_k / f_0)^-p, p grows with internal friction: glass and
   steel barely, wood a lot), and per-take variation: a global frequency
   factor (object size, fill level, grip position), per-mode ratio jitter,
   doublet splitting of shell modes (imperfect axisymmetry -> beating),
   amplitude jitter scaled by a mode-shape factor for where the pad lands,
   and damping jitter.  The gripper resting on the object during a tap adds
   contact damping.  The table has two impact-site variants: mid-panel (low
   panel modes dominate) and near a leg / edge (panel modes suppressed, the
   stiff local modes ring longer).  Compliant objects use the same machinery
   with 2-3 very low-Q body modes (case box, cover + page stack, stuffing,
   arm tissue).

4. Pin microphone chain.
   * Pad coupling: while in contact the object's vibration reaches the mic
     structurally through the foam pad, a compliance that acts as a
     2nd-order low-pass whose corner rises with normal force (compressed foam
     is stiffer): f_c = f_c0 (1 + F / F_0)^0.6.  Radiated sound also arrives
     through the air (weaker, no low-pass), which is all the mic hears of a
     ring after the pad lifts off.
   * Noise: servo gear whine (harmonics 1-3 of a mesh frequency proportional
     to joint speed) and holding-torque PWM hum (load dependent), broadband
     gear/motor noise scaled by motor activity, mains hum (50 or 60 Hz, one
     frequency per dataset, a random phase per take), pink ambient room
     noise and the capsule's white self noise.  The ambient path is partly
     occluded while the pad is pressed onto a surface.  Broadband noise is
     synthesised directly as STFT frames; tones are written into the STFT
     with the analytic window transform, so they stay phase-coherent.
   * Noise suppression (STFT, 1024 / 256): band powers in ~40 mel bands feed
     a minimum-statistics noise floor tracker (128 ms block minima over the
     last ~1 s, bias-compensated) and a downward expander: fully open 6 dB
     above the floor, below it the gain falls as (level / threshold)^1.5,
     floored at -20 dB; release 3 dB per frame, a 3-frame attack smoothing.
     Steady low-level noise (room, held servo hum, a steady soft hiss) is
     pushed down; the attack lag chops the first few milliseconds of quiet
     transients and the gain modulation adds a little "musical" distortion.
   * Capsule/codec high-pass (``recorders.sim.pin_mic.HighPass``: 2nd order,
     30 Hz, -6 dB at the corner, 12 dB/octave below): a real capsule's vent
     and the codec's DC blocker remove the sub-20 Hz body sway of soft
     contacts (before it, 23% of skin's power lay below 20 Hz).
   * AGC: 10 ms block RMS follower (fast attack, ~0.8 s release) driving a
     compressive gain (ratio 2:1, -6..+12 dB) on top of a per-take random
     placement gain, followed by a one-block look-ahead peak limiter.  The
     AGC pumps: the noise floor drops right after a loud knock and creeps
     back up in quiet stretches.
   * 16-bit quantisation with hard clipping at full scale.

Class difficulty comes from physics, not from label noise: leather, notebook
and plush share low-Q body thumps and overlapping texture parameter ranges
(synthetic plush fur can creak like leather, and its fibre hiss is partly
removed by the noise suppressor), and the wooden table's stiff local modes
(impact near a leg or edge) overlap the plastic lid's and the mug's range,
while glass, steel and ceramic have long, distinct rings, skin is a very low,
soft thump without high frequencies, and blank has no contact at all.

Modules: ``tables`` (classes, interactions, each material's physics), ``plan`` (step 1),
``contact`` (steps 2-3), ``mic_chain`` (step 4), ``dsp`` (STFT and filter helpers), ``synth``
(``synthesize_take``), ``dataset`` (``write_materials_dataset``: takes through the EpisodeWriter).

Cost: one 4 s take at 48 kHz is a handful of FFTs of ~2^18 points plus a few
STFTs of 750 x 1024; about 30-60 ms of one core.
"""
from __future__ import annotations

from .dataset import write_materials_dataset
from .synth import SynthTake, synthesize_take
from .tables import COMPLIANT_MATERIALS, INTERACTIONS, MATERIALS, RIGID_MATERIALS

__all__ = ["MATERIALS", "INTERACTIONS", "RIGID_MATERIALS", "COMPLIANT_MATERIALS",
           "SynthTake", "synthesize_take", "write_materials_dataset"]
