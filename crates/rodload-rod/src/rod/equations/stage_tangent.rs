//! The tangent equations at one stage as a matrix and its sources, for the step propagator
//! ([`crate::rod::propagate`]): δy' = A δy + Σ (the Fourier coefficients' and the tension
//! scale's sources), with the tendons' part (T6, T13) folded into A and the sources. The
//! tendons' pieces are shared with the column-by-column path ([`RodOde::add_tendon_tangents_at`]).

use nalgebra::{Const, OMatrix, Vector3};

use super::{Kinematics, RodOde, TendonJacobian, TendonStage};
use crate::rod::state::{Block, TDIM, Y};
use crate::rod::tendon;

/// The tangent equations at one stage: δy' = A δy + Σ_dir φ_b(s) series\[dir\] (for the
/// Fourier coefficient (dir, b)) + tension (for φ = ln κ).
#[derive(Debug, Clone, Copy)]
pub struct StageTangent {
    /// A's columns acting on (δθ, δn, δm) (δp enters nowhere), 12 rows each.
    pub a: [[f64; TDIM]; 9],
    /// The response of δy' to a unit Fourier coefficient per unit φ_b, by load direction.
    pub series: [[f64; TDIM]; 2],
    /// The tension scale's source (T13); zero without tendons here.
    pub tension: [f64; TDIM],
}

/// First tangent row the tangent equations read (δθ; δp enters nowhere).
pub const INPUT_ROW: usize = Block::Theta.row();

impl RodOde<'_> {
    /// [`StageTangent`] at the state `y` with kinematics `kin` (from the state derivative) and,
    /// where tendons act, their solved stage system `stage` (frictionless: friction carries
    /// tensions that the matrix does not hold).
    pub fn stage_tangent(&self, y: &Y, kin: &Kinematics, stage: Option<&TendonStage>) -> StageTangent {
        let full = self.tangent_blocks(y, kin).dense();
        let mut out = StageTangent { a: [[0.0; TDIM]; 9], series: [[0.0; TDIM]; 2], tension: [0.0; TDIM] };
        for (c, col) in out.a.iter_mut().enumerate() {
            for (r, v) in col.iter_mut().enumerate() {
                *v = full[(r, INPUT_ROW + c)];
            }
        }
        for (dir, b) in out.series.iter_mut().enumerate() {
            let e: Vector3<f64> = -self.load_factor * kin.r.column(dir);
            for c in 0..3 {
                b[Block::N.row() + c] = e[c];
            }
        }
        let Some(stage) = stage else { return out };
        debug_assert!(stage.carried.is_empty(), "the stage matrix holds no carried tensions");
        let tj = self.tendon_jacobian(stage);
        let mut unit = OMatrix::<f64, Const<TDIM>, Const<9>>::zeros();
        for c in 0..9 {
            unit[(INPUT_ROW + c, c)] = 1.0;
        }
        let mut part = OMatrix::<f64, Const<TDIM>, Const<9>>::zeros();
        self.add_tendon_tangents(&tj, kin, &unit, &mut part);
        for (c, col) in out.a.iter_mut().enumerate() {
            for (r, v) in col.iter_mut().enumerate() {
                *v += part[(r, c)];
            }
        }
        for (b, (tn, tm)) in out.series.iter_mut().zip(self.tendon_series_sources(&tj, kin)) {
            for c in 0..3 {
                b[Block::N.row() + c] += tn[c];
                b[Block::M.row() + c] = tm[c];
            }
        }
        let (tn, tm) = tendon_scale_source(stage, kin);
        for c in 0..3 {
            out.tension[Block::N.row() + c] = tn[c];
            out.tension[Block::M.row() + c] = tm[c];
        }
        out
    }

    /// The tendons' stage Jacobian (T6) of a frictionless stage.
    pub(super) fn tendon_jacobian(&self, stage: &TendonStage) -> TendonJacobian {
        let TendonStage { at, st, f_dead_b, solved, carried } = stage;
        let tens = self.stage_tensions(carried);
        let (x, e) = tendon::stage_jacobian(self.loads.tendons(), &tens, at.0, at.1, st, f_dead_b, solved);
        let loads = &solved.loads;
        TendonJacobian { x, e, force_b: loads.force_b, moment_b: loads.moment_b }
    }

    /// The tendons' part of a unit Fourier coefficient's source per unit φ_b, by load
    /// direction: ∂(n', m')_T/∂a = −R J_e λ e_dir.
    pub(super) fn tendon_series_sources(
        &self,
        tj: &TendonJacobian,
        kin: &Kinematics,
    ) -> [(Vector3<f64>, Vector3<f64>); 2] {
        std::array::from_fn(|dir| {
            let de = tj.e.column(dir) * self.load_factor;
            (-(kin.r * Vector3::new(de[0], de[1], de[2])), -(kin.r * Vector3::new(de[3], de[4], de[5])))
        })
    }
}

/// The tension scale's source (T13): ∂(f_T, l_T)/∂φ = diag(K) M⁻¹ (f_T, l_T), entering as
/// δn' = −R δf_T, δm' = −R δl_T.
pub(super) fn tendon_scale_source(stage: &TendonStage, kin: &Kinematics) -> (Vector3<f64>, Vector3<f64>) {
    let src = tendon::scale_response(&stage.solved, &stage.st);
    (-(kin.r * src.fixed_rows::<3>(0)), -(kin.r * src.fixed_rows::<3>(3)))
}
