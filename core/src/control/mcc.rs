//! The manifold convergence controller of Section 4, eq (18)-(24), and the hysteresis switch of
//! Figure 4.
//!
//! **The constant of eq (24).** With `V = z2_inf^2 / 2` (19) and `c_v = -V / T_V`, eq (22) reads
//! `G tau_MC = c_v - H x` with `G = z2_inf g B`, `H x = z2_inf g f_SF(x)`, `g = d z2_inf / dx`.
//! The pseudoinverse of the 1x2 row `G` is `pinv(g B) / z2_inf`, so
//! `tau_MC = pinv(g B) (-z2_inf^2 / (2 T_V) - z2_inf g f_SF) / z2_inf
//!         = -pinv(g B) [z2_inf / (2 T_V) + g f_SF]`:
//! the paper's `1 / (2 T_V)` is right. It means `z2_inf` itself decays with time constant
//! `2 T_V` while `V` decays with `T_V` (Figure 7), and the division by `z2_inf` cancels, so the
//! law has no singularity on the manifold.
//!
//! **Saturation and vanishing gradients** (issue 13). Eq (24) is continuous-time and
//! unbounded; [`mcc_move`] applies it through [`saturate_keeping_rate`] (the box point closest
//! to the asked rate, not an axis-wise clip), checks that the move still lowers `|z2_inf|` when
//! held for [`PROBE_S`], and where the inputs' gradient `g B` has (nearly) vanished uses a
//! finite-move [`probe`] instead, or yields to the state feedback inside the hysteresis band.

use nalgebra::{SMatrix, SVector};

use crate::model::vessel::{State, Tau};

use super::closed_loop::{saturate, ClosedLoop};
use super::config::{MccParams, TauLimits};
use super::predictor::{rk4, Predictor};

/// Below this share of the rate eq (24) asks for (`|z2_inf| / (2 T_V)`), the best the box can do
/// along `gB` counts as no authority: the inputs' gradient has (nearly) vanished and the
/// pseudoinverse asks for a command many times the box, flipping with the sign of `gB`.
pub const DEGENERATE_SHARE: f64 = 0.25;
/// How long a probe move of [`probe`] is held in its look-ahead, s.
pub const PROBE_S: f64 = 2.0;

/// What the MCC applies at one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MccMove {
    /// Eq (24), saturated by [`saturate_keeping_rate`].
    Gradient(Tau),
    /// The gradient along the inputs vanished; a probe move of [`probe`] lowers `|z2_inf|`.
    Probe(Tau),
    /// The gradient vanished and `|z2_inf| <= z2_tol2` (the accuracy Figure 4 accepts) or no
    /// probe lowers `|z2_inf|`: state feedback alone, and the MCC switches off (it comes back on
    /// past `z2_tol2` as usual).
    Yield,
}

/// The MCC's move at `x` (MCC on): eq (24) when the inputs can move `z2_inf` at a useful share
/// of the requested rate, else a [`probe`] while `|z2_inf| > z2_tol2`, else [`MccMove::Yield`].
///
/// At rest at `(0, Y, 0)` with the goal heading (issue 13's sideways start) `g B` is exactly zero:
/// with `a23 = a32 = 0` a constant sway/yaw input settles with `r = 0`, hence zero total
/// `tau_y` and `v = 0`, so it leaves `z2_inf = z2 + int v dt` unchanged to first order. Eq (24)
/// then gives nothing (its `0/0` is zero), and the same happens near folds of `z2_inf` where `gB`
/// changes sign between two control steps: there the MCC is a sliding mode on `gB = 0` that
/// chatters at the control rate with the boat at rest. Inside the hysteresis band such a point
/// is left to the state feedback, which ends within `z2_tol2` of the goal (Section 3.4).
///
/// Cost: one prediction more than eq (24) per MCC step (the held check), four more at
/// degenerate steps (the probe).
pub fn mcc_move(
    predictor: &Predictor,
    x: &State,
    z2_inf: f64,
    g_dirs: &SMatrix<f64, 1, 3>,
    mcc: &MccParams,
) -> MccMove {
    let t_v = mcc.t_v;
    let cl = &predictor.cl;
    let limits = &cl.limits;
    let tau_sf = cl.tau_sf(x);
    let tau_s = saturate(limits, &tau_sf).0;
    let gb = Tau::new(g_dirs[0], g_dirs[1]);
    let demand = z2_inf.abs() / (2.0 * t_v);
    let best_rate = box_corners(limits)
        .iter()
        .map(|c| -z2_inf.signum() * gb.dot(&(c - tau_s)))
        .fold(0.0, f64::max);
    if best_rate.is_finite() && best_rate >= DEGENERATE_SHARE * demand {
        let tau = tau_sf + tau_mc_directional(z2_inf, g_dirs, t_v);
        let tau = saturate_keeping_rate(limits, &gb, &tau);
        // The rate of eq (20) is first-order: it must still lower |z2_inf| when held.
        if held(predictor, x, |_| tau).is_some_and(|z| z.abs() < z2_inf.abs()) {
            return MccMove::Gradient(tau);
        }
    }
    if z2_inf.abs() <= mcc.z2_tol2 {
        return MccMove::Yield;
    }
    match probe(predictor, x, z2_inf) {
        Some(t) => MccMove::Probe(t),
        None => MccMove::Yield,
    }
}

fn box_corners(l: &TauLimits) -> [Tau; 4] {
    [
        Tau::new(l.tau_x_max, l.tau_y_max),
        Tau::new(l.tau_x_max, -l.tau_y_max),
        Tau::new(l.tau_x_min, l.tau_y_max),
        Tau::new(l.tau_x_min, -l.tau_y_max),
    ]
}

/// `z2_inf` after holding the command `command(x)` for [`PROBE_S`] from `x` in the closed
/// loop's model (RK4 at the predictor's step), or `None` if the prediction fails there.
fn held(predictor: &Predictor, x: &State, command: impl Fn(&State) -> Tau) -> Option<f64> {
    let cl = &predictor.cl;
    let steps = (PROBE_S / predictor.params.dt).ceil().max(1.0) as usize;
    let h = PROBE_S / steps as f64;
    let f = |x: &State| cl.x_dot_with(x, &command(x));
    let mut y = *x;
    for _ in 0..steps {
        y = rk4(f, &y, f(&y), h);
    }
    predictor.predict(&y).ok().map(|p| p.z2_inf)
}

/// A deterministic probe for a vanishing gradient: the finite difference of `V` (eq 19) along
/// the input directions, over a finite move instead of an infinitesimal one. Each of the four
/// moves "full ahead / full astern / full turn either way" (the other axis left to the state
/// feedback) is held for [`PROBE_S`] in the closed loop's model, and `z2_inf` is predicted from
/// where it ends; the move with the smallest `|z2_inf|` is returned if it beats the present
/// `|z2_inf|` by 1 % (state feedback alone keeps `z2_inf`, Section 3.4). Costs four predictions,
/// only at degenerate steps.
pub fn probe(predictor: &Predictor, x: &State, z2_inf: f64) -> Option<Tau> {
    let cl = &predictor.cl;
    let l = &cl.limits;
    let sf = saturate(l, &cl.tau_sf(x)).0;
    let moves = [
        (Some(l.tau_x_max), None),
        (Some(l.tau_x_min), None),
        (None, Some(l.tau_y_max)),
        (None, Some(-l.tau_y_max)),
    ];
    let mut best: Option<(f64, Tau)> = None;
    for (fx, fy) in moves {
        let command = |x: &State| {
            let s = saturate(l, &cl.tau_sf(x)).0;
            Tau::new(fx.unwrap_or(s[0]), fy.unwrap_or(s[1]))
        };
        if let Some(z) = held(predictor, x, command) {
            if best.is_none_or(|(b, _)| z.abs() < b) {
                best = Some((z.abs(), command(x)));
            }
        }
    }
    best.filter(|(a, t)| *a < 0.99 * z2_inf.abs() && *t != sf)
        .map(|(_, t)| t)
}

/// The three directions along which eq (24) needs the gradient `g = d z2_inf / dx`: the two
/// columns of `B` (eq 8) and `f_SF(x)`, the unsaturated state-feedback closed loop of eq (20)
/// including the known disturbance.
pub fn mcc_directions(cl: &ClosedLoop, x: &State) -> SMatrix<f64, 6, 3> {
    let b = cl.vessel.b_matrix();
    let f_sf = cl.x_dot_with(x, &cl.tau_sf(x));
    let mut d = SMatrix::<f64, 6, 3>::zeros();
    d.fixed_view_mut::<6, 2>(0, 0).copy_from(&b);
    d.set_column(2, &f_sf);
    d
}

/// `tau_MC` of eq (24) from `z2_inf` and the directional derivatives `[g B, g f_SF]` (see
/// [`mcc_directions`]). Zero when `g B` vanishes (the inputs cannot move `z2_inf`) or anything
/// is not finite.
pub fn tau_mc_directional(z2_inf: f64, g_dirs: &SMatrix<f64, 1, 3>, t_v: f64) -> Tau {
    let gb = Tau::new(g_dirs[0], g_dirs[1]);
    let gb2 = gb.norm_squared();
    if !(gb2.is_finite() && gb2 > 1e-12) {
        return Tau::zeros();
    }
    let bracket = z2_inf / (2.0 * t_v) + g_dirs[2];
    let tau = -gb * (bracket / gb2);
    if tau.iter().all(|v| v.is_finite()) {
        tau
    } else {
        Tau::zeros()
    }
}

/// `tau_MC` of eq (24) at state `x`, given `z2_inf(x)` and its full gradient.
pub fn tau_mc(cl: &ClosedLoop, x: &State, z2_inf: f64, grad: &SVector<f64, 6>, t_v: f64) -> Tau {
    let g = grad.transpose() * mcc_directions(cl, x);
    tau_mc_directional(z2_inf, &g, t_v)
}

/// Saturate `tau_SF + tau_MC` (eq 18) to the box `limits` keeping the rate of `z2_inf` that
/// eq (24) asked for, as far as the box allows.
///
/// The applied command changes `z2_inf` at the rate `gB . tau + (terms free of tau)` (eq 20), so
/// only the component of `tau` along `gB` matters to the MCC. Clipping each axis on its own
/// (as the actuator does) can turn that component around: with a small `gB` the request lies far
/// outside the box and the clipped corner may push `z2_inf` the wrong way, which at 10 Hz
/// becomes a bang-bang chatter between opposite corners with the boat at rest (the starts behind
/// the goal of issue 13). Here the command is the point of the box whose `gB . tau` is closest to
/// the request's and, among those, closest to the request: the rate of eq (20) keeps its sign
/// and gets all the authority the box has along `gB`.
pub fn saturate_keeping_rate(limits: &TauLimits, gb: &Tau, tau: &Tau) -> Tau {
    let (clipped, inside) = saturate(limits, tau);
    let a2 = gb.norm_squared();
    if (inside[0] && inside[1]) || !(a2.is_finite() && a2 > 1e-24) {
        return clipped;
    }
    let lo = Tau::new(limits.tau_x_min, -limits.tau_y_max);
    let hi = Tau::new(limits.tau_x_max, limits.tau_y_max);
    let corner = |sign: f64| Tau::from_fn(|i, _| if gb[i] * sign >= 0.0 { hi[i] } else { lo[i] });
    let (c_max, c_min) = (corner(1.0), corner(-1.0));
    let want = gb.dot(tau);
    if want >= gb.dot(&c_max) {
        return c_max;
    }
    if want <= gb.dot(&c_min) {
        return c_min;
    }
    // The segment of the box on the line gB . t = want, parametrised from the request's
    // projection p0 along the unit normal d of gB.
    let a = a2.sqrt();
    let d = Tau::new(-gb[1], gb[0]) / a;
    let p0 = tau + gb * ((want - gb.dot(tau)) / a2);
    let (mut t_lo, mut t_hi) = (f64::NEG_INFINITY, f64::INFINITY);
    for i in 0..2 {
        if d[i].abs() > 1e-12 {
            let (t1, t2) = ((lo[i] - p0[i]) / d[i], (hi[i] - p0[i]) / d[i]);
            t_lo = t_lo.max(t1.min(t2));
            t_hi = t_hi.min(t1.max(t2));
        }
    }
    if t_lo.is_nan() || t_hi.is_nan() || t_lo > t_hi {
        return clipped;
    }
    let t = 0.0f64.clamp(t_lo, t_hi);
    let out = saturate(limits, &(p0 + d * t)).0;
    if out.iter().all(|v| v.is_finite()) {
        out
    } else {
        clipped
    }
}

/// The hysteresis of Figure 4: the MCC switches off when `|z2_inf| < z2_tol1` and back on when
/// `|z2_inf| > z2_tol2`; in between it keeps its state. With `on_steps` n > 1 it switches on
/// only after n consecutive predictions beyond `z2_tol2`: a single noisy prediction (a GPS
/// jump moves `z2_inf` with the estimated position) does not start a run, a real offset
/// starts it n - 1 steps later. Beyond `2 z2_tol2` (the MCC's "far" runs) it switches on at
/// once: an offset that large is not the noise the count is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Hysteresis {
    pub on: bool,
    /// Consecutive predictions beyond `z2_tol2` so far.
    above: u32,
}

impl Hysteresis {
    pub fn update(&mut self, z2_inf: f64, tol1: f64, tol2: f64, on_steps: u32) -> bool {
        let a = z2_inf.abs();
        if a > tol2 {
            self.above = self.above.saturating_add(1);
            if self.above >= on_steps || a > 2.0 * tol2 {
                self.on = true;
            }
        } else {
            self.above = 0;
            if a < tol1 {
                self.on = false;
            }
        }
        self.on
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn rate_keeping_saturation_stays_in_the_box_and_gets_closest_along_gb(
            gx in -2.0f64..2.0, gy in -2.0f64..2.0, tx in -6.0f64..6.0, ty in -6.0f64..6.0,
            xmin in -1.0f64..=0.0,
        ) {
            let l = TauLimits { tau_x_max: 1.0, tau_x_min: xmin, tau_y_max: 0.8 };
            let (gb, req) = (Tau::new(gx, gy), Tau::new(tx, ty));
            let out = saturate_keeping_rate(&l, &gb, &req);
            prop_assert!(out[0] >= l.tau_x_min - 1e-12 && out[0] <= l.tau_x_max + 1e-12);
            prop_assert!(out[1].abs() <= l.tau_y_max + 1e-12);
            if saturate(&l, &req).1 == [true, true] {
                prop_assert_eq!(out, req);
            }
            // No point of the box gets gB . tau closer to the request's than `out`.
            let miss = (gb.dot(&out) - gb.dot(&req)).abs();
            for c in box_corners(&l) {
                prop_assert!(miss <= (gb.dot(&c) - gb.dot(&req)).abs() + 1e-9);
            }
        }
    }

    #[test]
    fn clipping_would_reverse_the_rate_keeping_does_not() {
        let l = TauLimits::default();
        let gb = Tau::new(1.0, -0.9);
        let req = Tau::new(-5.0, -6.0);
        let clipped = saturate(&l, &req).0;
        assert!(
            gb.dot(&req) > 0.0 && gb.dot(&clipped) < 0.0,
            "the example: clipping turns the rate around"
        );
        let kept = saturate_keeping_rate(&l, &gb, &req);
        assert!(gb.dot(&kept) > 0.0, "{kept:?}");
    }

    #[test]
    fn hysteresis_follows_figure_4() {
        let mut h = Hysteresis::default();
        assert!(
            !h.update(0.15, 0.1, 0.2, 1),
            "starts off and stays off inside the band"
        );
        assert!(h.update(0.25, 0.1, 0.2, 1));
        assert!(h.update(0.15, 0.1, 0.2, 1), "stays on inside the band");
        assert!(!h.update(0.05, 0.1, 0.2, 1));
        assert!(!h.update(-0.15, 0.1, 0.2, 1));
        assert!(h.update(-0.3, 0.1, 0.2, 1), "negative side too");
    }

    #[test]
    fn the_switch_on_waits_for_on_steps_in_a_row() {
        let mut h = Hysteresis::default();
        for k in 1..3 {
            assert!(!h.update(0.3, 0.1, 0.2, 3), "step {k} of 3");
        }
        assert!(
            !h.update(0.15, 0.1, 0.2, 3),
            "a dip into the band restarts the count"
        );
        assert!(!h.update(-0.3, 0.1, 0.2, 3));
        assert!(!h.update(0.3, 0.1, 0.2, 3));
        assert!(h.update(0.3, 0.1, 0.2, 3), "third in a row, either side");
        assert!(h.update(0.15, 0.1, 0.2, 3), "then Figure 4 as before");
        assert!(!h.update(0.05, 0.1, 0.2, 3));
        assert!(h.update(0.45, 0.1, 0.2, 3), "beyond 2 z2_tol2 at once");
    }
}
