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

use nalgebra::{SMatrix, SVector};

use crate::model::vessel::{State, Tau};

use super::closed_loop::ClosedLoop;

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

/// The hysteresis of Figure 4: the MCC switches off when `|z2_inf| < z2_tol1` and back on when
/// `|z2_inf| > z2_tol2`; in between it keeps its state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Hysteresis {
    pub on: bool,
}

impl Hysteresis {
    pub fn update(&mut self, z2_inf: f64, tol1: f64, tol2: f64) -> bool {
        let a = z2_inf.abs();
        if a > tol2 {
            self.on = true;
        } else if a < tol1 {
            self.on = false;
        }
        self.on
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hysteresis_follows_figure_4() {
        let mut h = Hysteresis::default();
        assert!(
            !h.update(0.15, 0.1, 0.2),
            "starts off and stays off inside the band"
        );
        assert!(h.update(0.25, 0.1, 0.2));
        assert!(h.update(0.15, 0.1, 0.2), "stays on inside the band");
        assert!(!h.update(0.05, 0.1, 0.2));
        assert!(!h.update(-0.15, 0.1, 0.2));
        assert!(h.update(-0.3, 0.1, 0.2), "negative side too");
    }
}
