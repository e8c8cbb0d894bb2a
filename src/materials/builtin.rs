//! Built-in materials: Ti-6Al-4V (Tables 1–2 with the readings of ERRATA.md), argon and
//! Ti-6Al-4V vapour (Table 2 and §3.1).

use super::{Material, Property};
use std::sync::Arc;

/// Names accepted in `[materials]` for the built-in materials.
pub const BUILTIN_NAMES: [&str; 3] = ["Ti6Al4V", "argon", "Ti6Al4V-vapor"];

/// Looks a built-in material up by its case-file name.
pub fn by_name(name: &str) -> Option<Material> {
    match name {
        "Ti6Al4V" => Some(ti6al4v()),
        "argon" => Some(argon()),
        "Ti6Al4V-vapor" => Some(ti6al4v_vapor()),
        _ => None,
    }
}

fn formula(source: &'static str, f: impl Fn(f64) -> f64 + Send + Sync + 'static) -> Property {
    Property::Formula { source, f: Arc::new(f) }
}

/// Ti-6Al-4V, Table 1 (scalars) and Table 2 (temperature-dependent ρ, C, k).
///
/// Readings (ERRATA.md): M = 0.0446 kg/mol (printed 446.07 g/mol), h = 19 W/(m² K),
/// γ = 1.92·10⁵ 1/m, latent heats in J/kg, emissivity 1 (radiation term as printed).
/// Table 2's liquid density line is held constant above T_LV = 3133 K (it would reach zero
/// at 7690 K). Not in the paper: the solid viscosity of Eq. 22, μ_s = 1000 μ_l = 5 Pa s (a keyhole
/// choice; Darcy damping, not μ_s, holds the solid still).
///
/// Grain (DEM) properties, not in the paper (its DEM parameters are in its ref. [53]):
/// Y = 113.8 GPa and ν = 0.342 are the bulk handbook values of annealed Ti-6Al-4V (grade 5;
/// e.g. ASM Aerospace Specification Metals data sheet); e = 0.5, μ = 0.5 and μ_r = 0.1 with
/// the `cdt` rolling model are keyhole's uncalibrated choice, of the order used in DEM
/// studies of gas-atomised metal powders. Calibrate them (angle of repose, tap density)
/// for quantitative spreading studies.
pub fn ti6al4v() -> Material {
    Material {
        name: "Ti6Al4V".into(),
        density: formula("Ti6Al4V density, Table 2 (held above the boiling point)", |t| {
            if t < 1268.0 {
                4420.0
            } else if t < 1923.0 {
                4420.0 - 0.154 * (t - 298.0)
            } else {
                // Table 2's liquid line would reach zero at 7690 K; above T_LV the metal is
                // vapour, so the line is held at its boiling-point value there.
                3920.0 - 0.680 * (t.min(3133.0) - 1923.0)
            }
        }),
        heat_capacity: formula("Ti6Al4V heat capacity, Table 2", |t| {
            if t < 1268.0 {
                411.5
            } else if t < 1923.0 {
                411.5 + 0.2 * t + 5e-7 * t * t
            } else {
                830.0
            }
        }),
        conductivity: formula("Ti6Al4V conductivity, Table 2", |t| {
            if t < 1268.0 {
                19.0
            } else if t < 1923.0 {
                -0.80 + 0.018 * t - 2e-6 * t * t
            } else if t < 1973.0 {
                33.4
            } else {
                34.6
            }
        }),
        solidus: 1878.0,
        liquidus: 1923.0,
        latent_heat_fusion: 2.88e5,
        boiling: 3133.0,
        latent_heat_vaporization: 4.7e6,
        molar_mass: 0.0446,
        viscosity: Property::Constant(0.005),
        solid_viscosity: 5.0,
        surface_tension: 1.5,
        surface_tension_gradient: -2.6e-4,
        permeability_coefficient: 5.56e6,
        darcy_constant: 1e-5,
        convection_coefficient: 19.0,
        emissivity: 1.0,
        fresnel_epsilon: 0.2,
        refractive_index: 3.47,
        attenuation: 1.92e5,
        youngs_modulus: 113.8e9,
        poisson_ratio: 0.342,
        restitution: 0.5,
        friction: 0.5,
        rolling_friction: 0.1,
        rolling_model: crate::dem::RollingModel::Cdt,
    }
}

/// Argon, Table 2.
pub fn argon() -> Material {
    Material {
        name: "argon".into(),
        density: formula("argon density 745.2 T^-1.05, Table 2", |t| 745.2 * t.powf(-1.05)),
        heat_capacity: Property::Constant(500.0),
        conductivity: formula("argon conductivity 0.00668 + 4.8e-5 T, Table 2", |t| 0.00668 + 0.000048 * t),
        viscosity: formula("argon viscosity 5.2e-7 T^0.68, Table 2", |t| 5.2e-7 * t.powf(0.68)),
        molar_mass: 0.039948,
        ..gas_defaults("argon")
    }
}

/// Ti-6Al-4V vapour: density of Table 2, k = 0.05 W/(m K), C = 717 J/(kg K),
/// μ = 2.4·10⁻⁴ Pa s (§3.1).
pub fn ti6al4v_vapor() -> Material {
    Material {
        name: "Ti6Al4V-vapor".into(),
        density: formula("Ti6Al4V vapour density 4685.5 T^-1.05, Table 2", |t| 4685.5 * t.powf(-1.05)),
        heat_capacity: Property::Constant(717.0),
        conductivity: Property::Constant(0.05),
        viscosity: Property::Constant(0.00024),
        molar_mass: 0.0446,
        ..gas_defaults("Ti6Al4V-vapor")
    }
}

/// A phase without melting, boiling, surface or optical properties.
fn gas_defaults(name: &str) -> Material {
    Material {
        name: name.into(),
        density: Property::Constant(1.0),
        heat_capacity: Property::Constant(1000.0),
        conductivity: Property::Constant(0.02),
        solidus: 0.0,
        liquidus: 0.0,
        latent_heat_fusion: 0.0,
        boiling: 0.0,
        latent_heat_vaporization: 0.0,
        molar_mass: 0.029,
        viscosity: Property::Constant(1.8e-5),
        solid_viscosity: 1.8e-5,
        surface_tension: 0.0,
        surface_tension_gradient: 0.0,
        permeability_coefficient: 5.56e6,
        darcy_constant: 1e-5,
        convection_coefficient: 0.0,
        emissivity: 0.0,
        fresnel_epsilon: 0.0,
        refractive_index: 1.0,
        attenuation: 0.0,
        youngs_modulus: 0.0,
        poisson_ratio: 0.0,
        restitution: 0.0,
        friction: 0.0,
        rolling_friction: 0.0,
        rolling_model: crate::dem::RollingModel::None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ti64_table2_values() {
        let m = ti6al4v();
        assert_eq!(m.density.at(300.0), 4420.0);
        assert!((m.density.at(1500.0) - (4420.0 - 0.154 * 1202.0)).abs() < 1e-9);
        assert!((m.density.at(2000.0) - (3920.0 - 0.68 * 77.0)).abs() < 1e-9);
        assert!((m.heat_capacity.at(1500.0) - (411.5 + 300.0 + 5e-7 * 2.25e6)).abs() < 1e-9);
        assert_eq!(m.heat_capacity.at(2500.0), 830.0);
        assert_eq!(m.conductivity.at(1950.0), 33.4);
        assert_eq!(m.conductivity.at(2500.0), 34.6);
        assert_eq!(m.molar_mass, 0.0446);
        assert!((m.density.at(9000.0) - m.density.at(3133.0)).abs() < 1e-12 && m.density.at(9000.0) > 3000.0);
        let a = argon();
        assert!((a.density.at(300.0) - 745.2 * 300f64.powf(-1.05)).abs() < 1e-12);
        assert!((a.conductivity.at(1000.0) - 0.05468).abs() < 1e-12);
        assert!((ti6al4v_vapor().density.at(3000.0) - 4685.5 * 3000f64.powf(-1.05)).abs() < 1e-12);
    }
}
