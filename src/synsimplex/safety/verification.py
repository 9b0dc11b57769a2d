"""Ver(x, plan) as the safety layer runs it every tick: keep-out polygons and Ver's numbers
validated once per tick, the plan's sweep shared by every check of the tick, and Algorithm 1's
S2M call (paper §Method Algorithm 1, Assumption 1 "Sound Verification"; docs/safety.md "S2M").

:class:`VerificationMixin` is part of :class:`~synsimplex.safety.layer.SafetyLayer` (it needs
the layer's ``config``, ``latency_s``, ``speed_cap_mps`` and per-tick caches)."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any, Callable, Sequence

import numpy as np
import shapely
from shapely.geometry import Polygon

from synsimplex.core.actions import CHECK_OK, Check, Constraint, Decision
from synsimplex.core.arbiter import select_action
from synsimplex.safety.interface import EgoState, Guardrails, Plan, Proposal
from synsimplex.safety.envelope import (
    PATH_START_TOLERANCE_M,
    SPEED_TOLERANCE_MPS,
    as_keep_out_polygon,
    check_number,
    check_downhill,
    fallback_window,
    plan_path,
    plan_sweep,
    stopping_horizon_from_reach,
    stopping_reach,
    swept_first_hits,
    verify_plan,
    verify_plan_validated,
)
from synsimplex.safety.footprint import BBOX_SLACK_M, KeepOutArrays, near_boxes
from synsimplex.safety.keep_out import keep_out_batch, keep_out_boxes, ring_arrays
from synsimplex.safety.tracking import TrackedObstacle


class VerificationMixin:
    """Ver and the keep-outs of :class:`~synsimplex.safety.layer.SafetyLayer` (see the module)."""

    config: Any
    latency_s: float
    speed_cap_mps: float
    _keep_out_cache: dict
    _clear_cache: dict
    _ver_geoms: dict
    _ver_numbers: Any

    def _ver_constants(self) -> tuple[float, ...] | None:
        """Ver's configuration numbers (a, τ, contact tolerance, step, scale, offset, brake ramp) validated
        once per config / latency with verify_plan's own checks; None if one fails (every call
        then goes through the public verify_plan, which raises its error)."""
        cfg = self.config
        cached = self._ver_numbers
        if cached is not None and cached[0] is cfg and cached[1] == self.latency_s:
            return cached[2]
        try:
            consts: tuple[float, ...] | None = (
                check_number("a_brake_mps2", cfg.a_brake_mps2, lo_open=True),
                check_number("latency_s", self.latency_s),
                check_number("contact_tolerance_m", cfg.contact_tolerance_m),
                check_number("step_m", cfg.ver_step_m, lo_open=True),
                check_number("scale", cfg.adjust_scale, lo_open=True),
                check_number("offset_m", cfg.adjust_offset_m),
                check_number("ramp_s", cfg.brake_ramp_s),
                check_downhill(self._downhill_mps2(), cfg.a_brake_mps2),
                self._fallback_after_s(),
            )
        except ValueError:
            consts = None
        self._ver_numbers = (cfg, self.latency_s, consts)
        return consts

    def _fallback_after_s(self) -> float | None:
        """When the brake can begin if Ver accepts this tick (s): the next tick, one control period
        on (None: the fallback's own path left out, the ``ver_checks_fallback_path`` mutant)."""
        cfg = self.config
        return float(check_number("control_period_s", cfg.control_period_s)) if cfg.ver_checks_fallback_path else None

    def _ver_fast(self, ego: EgoState, cap: float, lookahead_m: float) -> tuple[float, ...] | None:
        """The validated numbers of one Ver call (cap, v_ego, oh, lookahead + the constants), or
        None when one of them would fail verify_plan's checks (then the public path is taken)."""
        consts = self._ver_constants()
        if consts is None:
            return None
        oh = float(ego.front_overhang_m)
        la = float(lookahead_m)
        # (ego speed: finite and >= 0 by _check_ego; cap: inf or finite)
        if not (oh >= 0.0 and 0.0 <= la < math.inf and cap >= 0.0):
            return None
        # D_b at the speed bound over τ (braking.zone_speed_mps), as the braking zone
        return (float(cap), self._zone_speed(float(ego.speed_mps)), oh, la) + consts

    def _zone_ego(self, ego: EgoState) -> EgoState:
        """``ego`` at the speed Ver evaluates D_b at (the braking zone's speed bound,
        braking.zone_speed_mps); an ego whose speed is not a finite number ≥ 0 is passed as it is,
        for verify_plan to reject."""
        v = ego.speed_mps
        if type(v) is float and 0.0 <= v < math.inf:
            return replace(ego, speed_mps=self._zone_speed(v))
        return ego

    def _keep_outs(self, obstacles: Sequence[TrackedObstacle]) -> list[np.ndarray | Polygon]:
        """Keep-outs of ``obstacles`` (:func:`keep_out_polygon`) as :func:`keep_out_rings` gives
        them (the kernels' closed ring where it is certainly a simple polygon, else the Polygon),
        each computed once per tick (cached by footprint object; the cache is cleared at every
        :meth:`step`)."""
        cfg = self.config
        cache = self._keep_out_cache
        missing = [o.footprint for o in obstacles if id(o.footprint) not in cache]
        if missing:
            items, arrays = keep_out_batch(missing, cfg.keep_out_margin_m, cfg.keep_out_shadow_m)
            for fp, item in zip(missing, items):
                cache[id(fp)] = (fp, item)  # the footprint is held so that its id stays unique
            if arrays is not None:  # the search's arrays of this set, as _ver_arrays keys them (rings are themselves)
                self._ver_geoms[tuple(map(id, items))] = (items, arrays)
        return [cache[id(o.footprint)][1] for o in obstacles]

    @staticmethod
    def _polygons(keep_outs: Sequence[np.ndarray | Polygon]) -> list[Polygon]:
        """The keep-out polygons of :meth:`_keep_outs`' keep-outs (a ring's polygon has it as its exterior)."""
        return [shapely.polygons(k) if isinstance(k, np.ndarray) else k for k in keep_outs]

    def _plan_clear(self, proposal: Proposal, ego: EgoState, obstacles: Sequence[TrackedObstacle]) -> bool:
        """Ver with no look-ahead: the ML plan's swept footprint over the stopping horizon keeps
        clear of the keep-outs of ``obstacles`` (the speed cap is enforced separately).

        Ver's hits are per keep-out, so the verdict on a set is the AND of the verdicts on its
        members (:meth:`_plan_clear_each`). The layer asks it of the S2M obstacles, whose keep-outs
        the guardrails need in the same tick: without the box pre-filter (it would only add its
        own cost)."""
        return all(self._plan_clear_each(proposal, ego, obstacles, prefilter=False))

    def _plan_clear_each(self, proposal: Proposal, ego: EgoState, obstacles: Sequence[TrackedObstacle],
                         prefilter: bool = True) -> list[bool]:
        """:meth:`_plan_clear` of each obstacle alone, all in one batch. The plan's sweep and each
        obstacle's verdict are computed once per tick and shared by every call (the covered check,
        the zone promotion and the S2M response check); the sweep is keyed by the plan's path
        object and, for a valid target, the speed v = max(v_ego, target) (else the target), its
        only inputs besides the tick's ego and numbers, so a capped copy of the ML plan with the
        same v reuses it.

        An obstacle whose keep-out box (:func:`~synsimplex.safety.keep_out.keep_out_boxes`, an outer
        bound) is farther than Ver's box pre-filter reaches from every part of the sweep is clear
        without its keep-out being built (``prefilter``): Ver's own pre-filter would drop every pair
        of it (:func:`~synsimplex.safety.footprint.swept_first_hits`), so the verdict is the same."""
        if not obstacles:
            return []
        nums = self._ver_fast(ego, math.inf, 0.0)
        if nums is None:
            return [self._plan_clear_public(proposal, ego, [p]) for p in self._polygons(self._keep_outs(obstacles))]
        try:
            _plan, pairs, verdicts = self._clear_entry(proposal.plan, ego, nums)
        except Exception:  # an unverifiable plan is not clear
            return [False] * len(obstacles)
        if pairs is None:  # the plan itself fails Ver (or cannot be verified)
            return [False] * len(obstacles)
        missing = list({id(o.footprint): o for o in obstacles if id(o.footprint) not in verdicts}.values())
        if missing:
            tol = nums[6]
            cfg = self.config
            far = [False] * len(missing)  # (without the pre-filter, or where it fails: judge them by their keep-outs)
            if prefilter:
                try:
                    boxes = keep_out_boxes([o.footprint for o in missing], cfg.keep_out_margin_m, cfg.keep_out_shadow_m)
                    far = (~near_boxes(np.ascontiguousarray(pairs, dtype=np.float64), boxes, tol + BBOX_SLACK_M)
                           .any(axis=0)).tolist()
                except Exception:
                    pass
            near = []
            for o, f in zip(missing, far):
                if f:
                    verdicts[id(o.footprint)] = (o.footprint, True)  # (held: the id stays unique)
                else:
                    near.append(o)
            if near:
                self._fill_verdicts(pairs, near, verdicts, tol)
        return [verdicts[id(o.footprint)][1] for o in obstacles]

    def _plan_clear_public(self, proposal: Proposal, ego: EgoState, polys: list[Polygon]) -> bool:
        """:meth:`_plan_clear` through the public verify_plan (a config number fails its checks)."""
        cfg = self.config
        try:
            ok, _why = verify_plan(
                proposal.plan, self._zone_ego(ego), polys, math.inf, cfg.a_brake_mps2, self.latency_s,
                lookahead_m=0.0, contact_tolerance_m=cfg.contact_tolerance_m,
                scale=cfg.adjust_scale, offset_m=cfg.adjust_offset_m, step_m=cfg.ver_step_m,
                ramp_s=cfg.brake_ramp_s, downhill_mps2=self._downhill_mps2(), fallback_after_s=self._fallback_after_s(),
            )
        except Exception:  # an unverifiable plan is not clear
            return False
        return bool(ok)

    def _clear_entry(self, plan: Any, ego: EgoState, nums: tuple[float, ...]) -> tuple[Any, Any, dict[int, bool]]:
        """The tick's (plan, sweep corner pairs or None, {id(footprint): (footprint, clear)}) of this plan."""
        # (anything but a Plan with a plain-number target is keyed by itself: _clear_sweep judges it)
        shared = isinstance(plan, Plan) and type(plan.target_speed_mps) in (float, int)
        key: tuple = (id(plan.path), plan.target_speed_mps) if shared else ("plan", id(plan))
        target = plan.target_speed_mps if shared else None
        if type(target) is float and 0.0 <= target < math.inf:
            # a valid target enters the sweep only through v = max(v_ego, target) (the cap is inf):
            # the ML plan and its capped copy share it where their v is the same (an ego faster than both)
            key = (id(plan.path), "v", max(nums[1], target))
        entry = self._clear_cache.get(key)
        if entry is None:
            entry = (plan, self._clear_sweep(plan, ego, nums), {})
            self._clear_cache[key] = entry  # the plan (and its path) is held so that the id stays unique
        return entry

    def _ver_geometry(self, poly: Any) -> Any:
        """The keep-out as Ver checks it (:func:`as_keep_out_polygon`), or None where that raises;
        once per keep-out per tick (the plan check and Algorithm 1's Ver share it). A ring of
        :func:`keep_out_rings` is itself: its polygon is valid (certainly simple), so
        as_keep_out_polygon would return it unchanged."""
        if isinstance(poly, np.ndarray):
            return poly
        hit = self._ver_geoms.get(id(poly))
        if hit is None:
            try:
                geom = as_keep_out_polygon(poly, 0)
            except Exception:
                geom = None
            hit = (poly, geom)  # the keep-out is held so that its id stays unique
            self._ver_geoms[id(poly)] = hit
        return hit[1]

    def _ver_arrays(self, geoms: list[Any]) -> KeepOutArrays:
        """The first-hit search's arrays of these Ver geometries (:class:`KeepOutArrays`), once per
        tick per set (the plan check and Algorithm 1's Ver check the same keep-outs; kept in the
        per-tick ``_ver_geoms`` under the tuple of the geometries' ids, with the geometries held)."""
        key = tuple(map(id, geoms))
        hit = self._ver_geoms.get(key)
        if hit is None:
            hit = (geoms, self._arrays_of(geoms))
            self._ver_geoms[key] = hit
        return hit[1]

    def _arrays_of(self, geoms: list[Any]) -> KeepOutArrays:
        """:class:`KeepOutArrays` of Ver geometries: straight from the rings where every one is a
        ring (:meth:`KeepOutArrays.from_rings`), else of their polygons."""
        if all(isinstance(g, np.ndarray) for g in geoms):
            return KeepOutArrays.from_rings(geoms)
        return KeepOutArrays(np.asarray(self._polygons(geoms), dtype=object))

    def _fill_verdicts(self, pairs: np.ndarray, obstacles: list[TrackedObstacle], verdicts: dict, tol: float) -> None:
        """verdicts[id(footprint)] = (footprint, the sweep keeps clear of its keep-out: farther than
        ``tol``) for every obstacle, with one first-hit search over all of them (its hits are per
        keep-out)."""
        try:
            polys = self._keep_outs(obstacles)
        except Exception:  # a keep-out that cannot be built is not clear
            for o in obstacles:
                verdicts[id(o.footprint)] = (o.footprint, False)
            return
        good = []
        for o, p in zip(obstacles, polys):
            g = self._ver_geometry(p)
            if g is None:  # verify_plan raises on this keep-out: not clear
                verdicts[id(o.footprint)] = (o.footprint, False)
            else:
                good.append((o, g))
        if not good:
            return
        try:
            hit = (swept_first_hits(pairs, self._ver_arrays([g for _o, g in good]), tol) >= 0).tolist()
        except Exception:  # judge them one by one: a failing one is not clear
            hit = []
            for _o, g in good:
                try:
                    hit.append(bool(swept_first_hits(pairs, self._arrays_of([g]), tol)[0] >= 0))
                except Exception:
                    hit.append(True)
        for (o, _g), h in zip(good, hit):
            verdicts[id(o.footprint)] = (o.footprint, not h)

    @staticmethod
    def _clear_sweep(plan: Any, ego: EgoState, nums: tuple[float, ...]) -> np.ndarray | None:
        """The corner pairs of the plan's swept footprint over the stopping horizon with no
        look-ahead and no speed cap (verify_plan's steps), or None if the plan fails on its own."""
        cap, v_ego, oh, la, a, tau, _tol, step, sc, off, ramp, g, after = nums
        if not isinstance(plan, Plan):
            raise TypeError(f"verify_plan: plan must be a Plan, got {type(plan).__name__}")
        pts = plan_path(plan, cap, PATH_START_TOLERANCE_M, SPEED_TOLERANCE_MPS)
        if not isinstance(pts, np.ndarray):
            return None
        v = max(v_ego, float(plan.target_speed_mps))
        horizon = stopping_horizon_from_reach(stopping_reach(v, a, tau, oh, la, ramp, g), oh, sc, off)
        return plan_sweep(pts, horizon, step, ego.length_m, ego.width_m, oh,
                          fallback_window(v, after, horizon, la, a, tau, oh, ramp, g, sc, off))[1]

    def _s2m(
        self,
        state: Any,
        proposal: Proposal,
        recompute: Callable[[Guardrails], Proposal | None] | None,
        obstacles: list[TrackedObstacle],
        a_safe: Proposal,
    ) -> tuple[Decision, Guardrails]:
        """Algorithm 1 with Ver = verify_plan over the keep-outs of the unseen zone-1/2 obstacles."""
        cfg = self.config
        ego = state.ego
        v = float(ego.speed_mps)
        lookahead = cfg.s2m_lookahead_s * v
        # keep-outs: every unseen zone-1/2 obstacle (Ver only looks within its stopping horizon)
        polys = self._keep_outs(obstacles)
        # (the keep-outs' polylines, Guardrails.keep_out, are made only when read: issue 19, dec8)
        guardrails = Guardrails.of_arrays(
            ring_arrays(polys),
            self.speed_cap_mps,  # (speed_cap_mps, reason)
            f"{sum([o.in_band for o in obstacles])} unseen verified obstacle(s) within the braking zone + {cfg.s2m_lookahead_s:g} s look-ahead",
        )

        nums = self._ver_fast(ego, self.speed_cap_mps, lookahead)
        ver_polys = None
        if nums is not None:
            geoms = [self._ver_geometry(p) for p in polys]
            # (None: verify_plan raises its own error on this keep-out, below)
            ver_polys = None if any(g is None for g in geoms) else self._ver_arrays(geoms)

        def verify(_state: Any, action: Any) -> Check:
            if not isinstance(action, Proposal):
                return Check(False, (Constraint("proposal", f"not a Proposal: {type(action).__name__}"),))
            if ver_polys is not None:
                cap, v_ego, oh, la, a, tau, tol, step, sc, off, ramp, g, after = nums
                ok, why = verify_plan_validated(
                    action.plan, v_ego, ego.length_m, ego.width_m, oh, ver_polys, cap, a, tau, la, tol, step, sc, off, ramp,
                    g, after,
                )
            else:
                ok, why = verify_plan(
                    action.plan, self._zone_ego(ego), self._polygons(polys), self.speed_cap_mps, cfg.a_brake_mps2, self.latency_s,
                    lookahead_m=lookahead, contact_tolerance_m=cfg.contact_tolerance_m,
                    scale=cfg.adjust_scale, offset_m=cfg.adjust_offset_m, step_m=cfg.ver_step_m,
                    ramp_s=cfg.brake_ramp_s, downhill_mps2=self._downhill_mps2(), fallback_after_s=self._fallback_after_s(),
                )
            return CHECK_OK if ok else Check(False, (Constraint("ver_plan", why),))

        rc = None if recompute is None else (lambda _s, g: recompute(g))
        decision = select_action(state, proposal, verify, rc, a_safe, lambda _s, _a: guardrails)
        return decision, guardrails


__all__ = ["VerificationMixin"]
