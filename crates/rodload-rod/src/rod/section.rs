//! Rod geometry and material → the stiffness matrices of the Cosserat constitutive law.
//!
//! ```text
//! n = R K_se (v − v*),   m = R K_bt (u − u*)                     (paper eq. 4)
//! K_se = diag(G A, G A, E A),   K_bt = diag(E I_x, E I_y, G J)
//! ```
//! This is the only place where A, I, J, K_se and K_bt are computed.

use nalgebra::Vector3;
use std::f64::consts::PI;

use crate::error::RodError;

/// Cross-section of the rod, constant along its length.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Section {
    /// Solid circle of the given diameter \[m\].
    Circle {
        /// Diameter \[m\].
        diameter_m: f64,
    },
    /// Solid rectangle: `width_m` along the local x axis, `height_m` along the local y axis \[m\].
    Rectangle {
        /// Extent along the local x axis \[m\].
        width_m: f64,
        /// Extent along the local y axis \[m\].
        height_m: f64,
    },
}

impl Section {
    /// Area A \[m²\].
    pub fn area_m2(&self) -> f64 {
        match *self {
            Section::Circle { diameter_m: d } => PI * d * d / 4.0,
            Section::Rectangle { width_m: w, height_m: h } => w * h,
        }
    }

    /// Second moments of area about the local x and y axes \[m⁴\].
    ///
    /// ```text
    /// circle:    I_x = I_y = π d⁴ / 64
    /// rectangle: I_x = w h³ / 12  (bending about x, curvature u_x),  I_y = h w³ / 12
    /// ```
    pub fn second_moments_m4(&self) -> (f64, f64) {
        match *self {
            Section::Circle { diameter_m: d } => {
                let i = PI * d.powi(4) / 64.0;
                (i, i)
            }
            Section::Rectangle { width_m: w, height_m: h } => (w * h.powi(3) / 12.0, h * w.powi(3) / 12.0),
        }
    }

    /// Torsion constant J \[m⁴\] (the "polar moment" of the paper's K_bt).
    ///
    /// ```text
    /// circle:    J = π d⁴ / 32 = I_x + I_y
    /// rectangle: J = a b³ [1/3 − 0.21 (b/a)(1 − b⁴/(12 a⁴))],  a ≥ b   (Roark, Table 10.7)
    /// ```
    /// For a rectangle the Saint-Venant torsion constant is used, not I_x + I_y, which
    /// would overestimate the torsional stiffness of a square by 18%.
    pub fn torsion_constant_m4(&self) -> f64 {
        match *self {
            Section::Circle { diameter_m: d } => PI * d.powi(4) / 32.0,
            Section::Rectangle { width_m: w, height_m: h } => {
                let (a, b) = if w >= h { (w, h) } else { (h, w) };
                let r = b / a;
                a * b.powi(3) * (1.0 / 3.0 - 0.21 * r * (1.0 - r.powi(4) / 12.0))
            }
        }
    }

    /// The largest bending stress over the section's surface \[Pa\] under the bending moments
    /// `m_x_nm`, `m_y_nm` about the local x and y axes (the material frame's components of the
    /// internal moment m; the torsion m_z adds shear, not normal stress):
    ///
    /// ```text
    /// circle:    σ = |m_⊥| c / I,   m_⊥ = (m_x² + m_y²)^½, c = d/2, I = π d⁴/64
    /// rectangle: σ = |m_x| (h/2) / I_x + |m_y| (w/2) / I_y      (at a corner)
    /// ```
    /// (beam theory: the normal stress is linear across the section, M c / I at the fibre
    /// farthest from the neutral axis).
    pub fn bending_stress_pa(&self, m_x_nm: f64, m_y_nm: f64) -> f64 {
        let (ix, iy) = self.second_moments_m4();
        match *self {
            Section::Circle { diameter_m: d } => m_x_nm.hypot(m_y_nm) * (d / 2.0) / ix,
            Section::Rectangle { width_m: w, height_m: h } => {
                m_x_nm.abs() * (h / 2.0) / ix + m_y_nm.abs() * (w / 2.0) / iy
            }
        }
    }

    /// Radius of the smallest circle around the section \[m\] (for contact geometry).
    pub fn outer_radius_m(&self) -> f64 {
        match *self {
            Section::Circle { diameter_m: d } => d / 2.0,
            Section::Rectangle { width_m: w, height_m: h } => 0.5 * (w * w + h * h).sqrt(),
        }
    }
}

/// Linear-elastic, isotropic material.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Material {
    /// Young's modulus E \[Pa\].
    pub youngs_modulus_pa: f64,
    /// Shear modulus G \[Pa\].
    pub shear_modulus_pa: f64,
    /// Density ρ [kg/m³]; needed only for gravity.
    pub density_kg_m3: Option<f64>,
}

/// A straight or uniformly precurved rod: length, section, material, stress-free curvature.
#[derive(Debug, Clone, PartialEq)]
pub struct Rod {
    /// Arc length L of the undeformed rod \[m\].
    pub length_m: f64,
    /// Cross-section.
    pub section: Section,
    /// Material.
    pub material: Material,
    /// Stress-free curvature u* in the local frame [rad/m] (zero for a straight rod).
    pub precurvature_rad_per_m: Vector3<f64>,
}

/// Derived quantities of eq. (4), computed once from a [`Rod`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stiffness {
    /// Area A \[m²\].
    pub area_m2: f64,
    /// Second moments about local x, y \[m⁴\].
    pub i_x_m4: f64,
    /// See `i_x_m4`.
    pub i_y_m4: f64,
    /// Torsion constant J \[m⁴\].
    pub j_m4: f64,
    /// diag(GA, GA, EA) \[N\].
    pub k_se: Vector3<f64>,
    /// diag(E I_x, E I_y, G J) [N·m²].
    pub k_bt: Vector3<f64>,
    /// Elementwise inverse of `k_se` [1/N].
    pub k_se_inv: Vector3<f64>,
    /// Elementwise inverse of `k_bt` [1/(N·m²)].
    pub k_bt_inv: Vector3<f64>,
}

impl Stiffness {}

impl Rod {
    /// A validated rod. Every dimension and modulus must be finite and positive.
    pub fn new(
        length_m: f64,
        section: Section,
        material: Material,
        precurvature_rad_per_m: Vector3<f64>,
    ) -> Result<Self, RodError> {
        let positive = |name: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 { Ok(()) } else { Err(RodError::NotPositive { name, value: v }) }
        };
        positive("length_m", length_m)?;
        match section {
            Section::Circle { diameter_m } => positive("diameter_m", diameter_m)?,
            Section::Rectangle { width_m, height_m } => {
                positive("width_m", width_m)?;
                positive("height_m", height_m)?;
            }
        }
        positive("youngs_modulus_pa", material.youngs_modulus_pa)?;
        positive("shear_modulus_pa", material.shear_modulus_pa)?;
        if let Some(rho) = material.density_kg_m3 {
            positive("density_kg_m3", rho)?;
        }
        if !precurvature_rad_per_m.iter().all(|c| c.is_finite()) {
            return Err(RodError::NotFinite { name: "precurvature_rad_per_m" });
        }
        Ok(Self { length_m, section, material, precurvature_rad_per_m })
    }

    /// The quantities of eq. (4).
    pub fn stiffness(&self) -> Stiffness {
        let a = self.section.area_m2();
        let (ix, iy) = self.section.second_moments_m4();
        let j = self.section.torsion_constant_m4();
        let (e, g) = (self.material.youngs_modulus_pa, self.material.shear_modulus_pa);
        let k_se = Vector3::new(g * a, g * a, e * a);
        let k_bt = Vector3::new(e * ix, e * iy, g * j);
        Stiffness {
            area_m2: a,
            i_x_m4: ix,
            i_y_m4: iy,
            j_m4: j,
            k_se,
            k_bt,
            k_se_inv: k_se.map(|k| 1.0 / k),
            k_bt_inv: k_bt.map(|k| 1.0 / k),
        }
    }

    /// Weight per unit length ρ A [kg/m], if the density is known.
    pub fn mass_per_length_kg_m(&self) -> Option<f64> {
        self.material.density_kg_m3.map(|rho| rho * self.section.area_m2())
    }

    /// Characteristic force E I / L² \[N\]: the scale of loads that bend the rod by order one.
    pub fn force_scale_n(&self) -> f64 {
        let k = self.stiffness();
        k.k_bt.x.min(k.k_bt.y) / (self.length_m * self.length_m)
    }

    /// The paper's spring-steel wire (ASTM A228): d = 1.4 mm, E = 207 GPa, G = 79 GPa, ρ = 7850 kg/m³.
    pub fn spring_steel_wire(length_m: f64) -> Self {
        Self {
            length_m,
            section: Section::Circle { diameter_m: 1.4e-3 },
            material: Material { youngs_modulus_pa: 207e9, shear_modulus_pa: 79e9, density_kg_m3: Some(7850.0) },
            precurvature_rad_per_m: Vector3::zeros(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_wire_moment_of_inertia() {
        // Paper §III-A: d = 1.4 mm gives I = J/2 = 1.89e-13 m⁴.
        let k = Rod::spring_steel_wire(0.2).stiffness();
        assert!((k.i_x_m4 - 1.8857e-13).abs() < 1e-17);
        assert!((k.j_m4 - 2.0 * k.i_x_m4).abs() < 1e-25);
    }

    #[test]
    fn square_torsion_constant_matches_saint_venant() {
        // Exact Saint-Venant value for a square of side a: J = 0.1406 a⁴ (Timoshenko & Goodier).
        let s = Section::Rectangle { width_m: 4e-3, height_m: 4e-3 };
        let a4 = 4e-3f64.powi(4);
        assert!((s.torsion_constant_m4() / a4 - 0.1406).abs() < 2e-3);
    }

    #[test]
    fn bending_stress_is_the_moment_over_the_section_modulus() {
        // Handbook section moduli (Roark, Table 9.1): solid circle Z = π d³/32, rectangle bent
        // about its width Z = w h²/6; σ = M / Z.
        let d = 1.4e-3;
        let c = Section::Circle { diameter_m: d };
        let z_circle = PI * d.powi(3) / 32.0;
        let sigma = c.bending_stress_pa(0.03, -0.04);
        assert!((sigma - 0.05 / z_circle).abs() <= 1e-12 * sigma, "{sigma}");
        let (w, h) = (4e-3, 1e-3);
        let r = Section::Rectangle { width_m: w, height_m: h };
        let sigma_x = r.bending_stress_pa(0.02, 0.0);
        assert!((sigma_x - 0.02 / (w * h * h / 6.0)).abs() <= 1e-12 * sigma_x);
        // Both moments: the corner carries the two peaks at once.
        let both = r.bending_stress_pa(0.02, -0.01);
        assert!((both - sigma_x - 0.01 / (h * w * w / 6.0)).abs() <= 1e-12 * both);
    }

    #[test]
    fn rejects_non_positive_dimensions() {
        let m = Material { youngs_modulus_pa: 1e9, shear_modulus_pa: 1e9, density_kg_m3: None };
        let e = Rod::new(-0.1, Section::Circle { diameter_m: 1e-3 }, m, Vector3::zeros());
        assert!(matches!(e, Err(RodError::NotPositive { name: "length_m", .. })));
    }
}
