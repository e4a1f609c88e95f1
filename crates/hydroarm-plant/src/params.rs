//! Physical parameters of the arm and the water (docs/model.md §1 and §7, paper Table 1).

use serde::{Deserialize, Serialize};

use crate::error::{PlantError, Result};

/// How the added-mass (inertia) part of the Morison force is modelled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AddedMass {
    /// The paper's form: the force per length is `Cm ρ π D²/4 · d v_n/dt`, with
    /// `v_n` the normal-velocity expression of each strip (eqs. 10–15).
    #[default]
    Paper,
    /// Strip-theory added mass derived from the fluid's kinetic energy
    /// `½ ∫ Cm ρ π D²/4 v_n² ds` by Lagrange's equations: the same added-mass
    /// matrix as [`AddedMass::Paper`], with velocity terms that differ from the
    /// paper's by a gyroscopic (power-free) torque.
    Lagrangian,
    /// No added mass.
    None,
}

/// Parameters of the two-link arm and its environment. SI units throughout.
///
/// `Default` holds the paper's Table 1 plus the drag and added-mass
/// coefficients the paper does not state (Cd = 1.2, Cm = 1.0).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlantParams {
    /// Length of link 1 `L1` (m).
    pub l1: f64,
    /// Length of link 2 `L2` (m).
    pub l2: f64,
    /// Mass of link 1 `m1` (kg).
    pub m1: f64,
    /// Mass of link 2 `m2` (kg).
    pub m2: f64,
    /// Diameter of link 1 `D1` (m).
    pub d1: f64,
    /// Diameter of link 2 `D2` (m).
    pub d2: f64,
    /// Density of the water `ρ` (kg/m³).
    pub rho: f64,
    /// Density of the link material `ρ_m` (kg/m³); must exceed `rho`.
    pub rho_m: f64,
    /// Gravitational acceleration `g` (m/s²); zero switches gravity off.
    pub g: f64,
    /// Drag coefficient `Cd` of a cylinder in cross-flow.
    pub cd: f64,
    /// Added-mass coefficient `Cm`.
    pub cm: f64,
    /// Point mass at the tip of link 2 (kg); full weight, no water terms.
    pub payload_mass: f64,
    /// Added-mass model.
    pub added_mass: AddedMass,
}

impl Default for PlantParams {
    fn default() -> Self {
        Self {
            l1: 0.14,
            l2: 0.26,
            m1: 1.0,
            m2: 2.0,
            d1: 0.06,
            d2: 0.10,
            rho: 1000.0,
            rho_m: 1680.0,
            g: 9.8,
            cd: 1.2,
            cm: 1.0,
            payload_mass: 0.0,
            added_mass: AddedMass::Paper,
        }
    }
}

impl PlantParams {
    /// Checks every field against its domain (lengths 0.01–10 m, masses
    /// 0.01–1000 kg, diameters 1 mm–1 m, ρ 1–2000 kg/m³ below ρ_m 10–25 000
    /// kg/m³, g 0–30 m/s², Cd 0–10, Cm 0–5, payload 0–100 kg); the error names
    /// the first offending field, its value and its domain.
    pub fn validate(&self) -> Result<()> {
        for (field, value, lo, hi, reason) in self.domains() {
            if !value.is_finite() {
                return Err(invalid(field, value, "must be finite"));
            }
            if !(lo..=hi).contains(&value) {
                return Err(invalid(field, value, reason));
            }
        }
        if self.rho >= self.rho_m {
            return Err(invalid(
                "rho",
                self.rho,
                "must be below rho_m (the links must be denser than the water)",
            ));
        }
        Ok(())
    }

    /// Each numeric field with its domain `[lo, hi]` and the message that states it:
    /// an arm of a laboratory or work-class scale, in water or any fluid lighter
    /// than its links.
    fn domains(&self) -> [(&'static str, f64, f64, f64, &'static str); 12] {
        [
            ("l1", self.l1, 0.01, 10.0, "must be in [0.01, 10] m"),
            ("l2", self.l2, 0.01, 10.0, "must be in [0.01, 10] m"),
            ("m1", self.m1, 0.01, 1000.0, "must be in [0.01, 1000] kg"),
            ("m2", self.m2, 0.01, 1000.0, "must be in [0.01, 1000] kg"),
            ("d1", self.d1, 0.001, 1.0, "must be in [0.001, 1] m"),
            ("d2", self.d2, 0.001, 1.0, "must be in [0.001, 1] m"),
            ("rho", self.rho, 1.0, 2000.0, "must be in [1, 2000] kg/m³"),
            (
                "rho_m",
                self.rho_m,
                10.0,
                25_000.0,
                "must be in [10, 25000] kg/m³",
            ),
            ("g", self.g, 0.0, 30.0, "must be in [0, 30] m/s²"),
            ("cd", self.cd, 0.0, 10.0, "must be in [0, 10]"),
            ("cm", self.cm, 0.0, 5.0, "must be in [0, 5]"),
            (
                "payload_mass",
                self.payload_mass,
                0.0,
                100.0,
                "must be in [0, 100] kg",
            ),
        ]
    }

    /// Moments of inertia `I_i = m_i (3 r_i² + L_i²) / 12` of the links about their centres.
    pub fn link_inertias(&self) -> [f64; 2] {
        let inertia = |m: f64, d: f64, l: f64| m * (3.0 * (0.5 * d).powi(2) + l * l) / 12.0;
        [
            inertia(self.m1, self.d1, self.l1),
            inertia(self.m2, self.d2, self.l2),
        ]
    }
}

fn invalid(field: &'static str, value: f64, reason: &'static str) -> PlantError {
    PlantError::InvalidParameter {
        field,
        value,
        reason,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_match_table_1() {
        let p = PlantParams::default();
        p.validate().unwrap();
        assert_eq!((p.l1, p.l2, p.m1, p.m2), (0.14, 0.26, 1.0, 2.0));
        assert_eq!(
            (p.d1, p.d2, p.rho, p.rho_m, p.g),
            (0.06, 0.10, 1000.0, 1680.0, 9.8)
        );
    }

    #[test]
    fn a_value_outside_its_domain_is_refused_with_the_domain() {
        let p = PlantParams {
            l2: 1e300,
            ..PlantParams::default()
        };
        let err = p.validate().unwrap_err().to_string();
        assert!(
            err.contains("`l2`") && err.contains("[0.01, 10] m"),
            "{err}"
        );
        // Both ends of every domain are valid.
        for k in 0..12 {
            for end in [2, 3] {
                let mut p = PlantParams {
                    rho: 1.0,
                    ..PlantParams::default()
                };
                let (_, _, lo, hi, _) = p.domains()[k];
                let v = if end == 2 { lo } else { hi };
                let fields: [&mut f64; 12] = [
                    &mut p.l1,
                    &mut p.l2,
                    &mut p.m1,
                    &mut p.m2,
                    &mut p.d1,
                    &mut p.d2,
                    &mut p.rho,
                    &mut p.rho_m,
                    &mut p.g,
                    &mut p.cd,
                    &mut p.cm,
                    &mut p.payload_mass,
                ];
                *fields.into_iter().nth(k).unwrap() = v;
                if p.rho < p.rho_m {
                    p.validate().unwrap();
                }
            }
        }
    }

    #[test]
    fn rejects_each_bad_field_by_name() {
        type Mutation = (&'static str, fn(&mut PlantParams));
        let cases: [Mutation; 12] = [
            ("l1", |p| p.l1 = 0.0),
            ("l2", |p| p.l2 = 1e300),
            ("d2", |p| p.d2 = 5e-324),
            ("cm", |p| p.cm = 6.0),
            ("m1", |p| p.m1 = 2000.0),
            ("m2", |p| p.m2 = -1.0),
            ("d1", |p| p.d1 = f64::NAN),
            ("rho_m", |p| p.rho_m = f64::INFINITY),
            ("cd", |p| p.cd = -0.1),
            ("payload_mass", |p| p.payload_mass = -2.0),
            ("rho", |p| p.rho = 2000.0),
            ("g", |p| p.g = f64::NEG_INFINITY),
        ];
        for (name, mutate) in cases {
            let mut p = PlantParams::default();
            mutate(&mut p);
            match p.validate() {
                Err(PlantError::InvalidParameter { field, .. }) => assert_eq!(field, name),
                other => panic!("{name}: expected an error, got {other:?}"),
            }
        }
    }

    #[test]
    fn error_message_names_field_and_value() {
        let p = PlantParams {
            m1: -3.5,
            ..Default::default()
        };
        let msg = p.validate().unwrap_err().to_string();
        assert!(msg.contains("m1") && msg.contains("-3.5"), "{msg}");
    }

    #[test]
    fn serde_rejects_unknown_fields_and_fills_defaults() {
        let p: PlantParams = serde_json::from_str(r#"{"cd": 0.8, "added_mass": "none"}"#).unwrap();
        assert_eq!(p.cd, 0.8);
        assert_eq!(p.added_mass, AddedMass::None);
        assert_eq!(p.l2, 0.26);
        assert!(serde_json::from_str::<PlantParams>(r#"{"mass": 1.0}"#).is_err());
    }
}
