//! Isotropic linear thermo-elastic material and its derived moduli.

use serde::Deserialize;

use crate::SolidError;

/// Material parameters in SI units.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Material {
    /// kg/m^3
    pub density: f64,
    /// Pa
    pub youngs_modulus: f64,
    pub poisson_ratio: f64,
    /// W/(m K)
    pub thermal_conductivity: f64,
    /// J/(kg K)
    pub specific_heat: f64,
    /// 1/K (linear expansion coefficient alpha)
    #[serde(default)]
    pub thermal_expansion: f64,
    /// K: the stress-free temperature T_0 (also the temperature of the
    /// linearised thermo-elastic coupling term T_0 beta tr eps').
    pub reference_temperature: f64,
}

impl Material {
    pub fn validate(&self) -> Result<(), SolidError> {
        let positive = [
            ("material.density", self.density),
            ("material.youngs_modulus", self.youngs_modulus),
            ("material.thermal_conductivity", self.thermal_conductivity),
            ("material.specific_heat", self.specific_heat),
            ("material.reference_temperature", self.reference_temperature),
        ];
        for (key, v) in positive {
            if !(v > 0.0 && v.is_finite()) {
                return Err(SolidError::Config(format!(
                    "`{key}` must be positive and finite, got {v}"
                )));
            }
        }
        if !(self.poisson_ratio > -1.0 && self.poisson_ratio < 0.5) {
            return Err(SolidError::Config(format!(
                "`material.poisson_ratio` must lie in (-1, 0.5) for a compressible solid, got {}",
                self.poisson_ratio
            )));
        }
        if !self.thermal_expansion.is_finite() {
            return Err(SolidError::Config(
                "`material.thermal_expansion` must be finite".into(),
            ));
        }
        Ok(())
    }

    /// Lamé's first parameter lambda (Pa).
    pub fn lambda(&self) -> f64 {
        let (e, nu) = (self.youngs_modulus, self.poisson_ratio);
        e * nu / ((1.0 + nu) * (1.0 - 2.0 * nu))
    }

    /// Shear modulus mu (Pa).
    pub fn mu(&self) -> f64 {
        self.youngs_modulus / (2.0 * (1.0 + self.poisson_ratio))
    }

    /// Stress-temperature modulus beta = -(3 lambda + 2 mu) alpha (Pa/K):
    /// sigma = C : eps + beta (T - T_0) I. Negative for expanding materials.
    pub fn stress_temperature_modulus(&self) -> f64 {
        -(3.0 * self.lambda() + 2.0 * self.mu()) * self.thermal_expansion
    }
}
