//! Gain scheduling (docs/model.md §12.2): in the `gains` and `gains+residual`
//! control modes each agent step's action multiplies a chosen set of the
//! baseline's parameters by `exp(a · ln R)`, `a ∈ [−1, 1]` per parameter and
//! joint, for the step's ticks; and the per-episode randomisation of the
//! controller's parameters.

use std::collections::BTreeMap;

use hydroarm_control::{Baseline, Gains, Param, Section};
use hydroarm_numerics::fast::scalar::{exp, ln};
use serde::{Deserialize, Serialize};

use crate::config::Range;
use crate::error::{invalid, Result};

/// Which parameters the action schedules, and by how much.
///
/// A section left out (`None`) takes its default for the baseline:
/// `observer: ["bandwidth"]` and, for the law, `["k1", "psi", "varpi"]`
/// (GFTSMC, SMC), `["k2", "psi", "varpi"]` (FTSMC), `["kp", "kd"]` (PD,
/// CTC) or `["kp", "ki", "kd"]` (PID); `limiter` schedules nothing unless
/// given.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ScheduleConfig {
    /// Observer parameters (`k1`, `k2`, `k3`, `eta1..3`, or `bandwidth`:
    /// `(k1, k2, k3)` scaled by `(ω, ω², ω³)`).
    pub observer: Option<Vec<String>>,
    /// Law parameters (`k1`, `k2`, `epsilon`, `psi`, `varpi`; `kp`, `ki`,
    /// `kd`, `integral_limit`).
    pub law: Option<Vec<String>>,
    /// Limiter parameters (`mu`, `phi_max`).
    pub limiter: Vec<String>,
    /// The range `R > 1`: each factor lies in `[1/R, R]`.
    pub range: f64,
}

impl Default for ScheduleConfig {
    fn default() -> Self {
        Self {
            observer: None,
            law: None,
            limiter: Vec::new(),
            range: 4.0,
        }
    }
}

/// One scheduled quantity.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Knob {
    /// One parameter.
    Param(Param),
    /// The observer's bandwidth `ω`: `(k1, k2, k3) · (ω, ω², ω³)`.
    Bandwidth,
}

impl Knob {
    /// `section.name`, e.g. `law.k1`, `observer.bandwidth`.
    pub fn key(self) -> String {
        match self {
            Knob::Param(p) => p.key(),
            Knob::Bandwidth => "observer.bandwidth".to_owned(),
        }
    }

    /// The parameters it scales, with the power of the factor each takes
    /// (no allocation: it runs at every agent step).
    fn scales(self) -> impl Iterator<Item = (Param, i32)> {
        let (all, n) = match self {
            Knob::Param(p) => ([(p, 1), (p, 1), (p, 1)], 1),
            Knob::Bandwidth => (
                [
                    (Param::ObserverK1, 1),
                    (Param::ObserverK2, 2),
                    (Param::ObserverK3, 3),
                ],
                3,
            ),
        };
        all.into_iter().take(n)
    }
}

/// A resolved, validated schedule.
#[derive(Debug, Clone, PartialEq)]
pub struct Schedule {
    knobs: Vec<Knob>,
    range: f64,
    ln_range: f64,
}

/// The default law parameters a schedule takes for `baseline`.
fn default_law(baseline: &Baseline) -> Vec<&'static str> {
    let candidates: &[&str] = if baseline.uses(Param::Psi) {
        if baseline.uses(Param::K1) {
            &["k1", "psi", "varpi"]
        } else {
            &["k2", "psi", "varpi"]
        }
    } else if baseline.uses(Param::Ki) {
        &["kp", "ki", "kd"]
    } else {
        &["kp", "kd"]
    };
    candidates.to_vec()
}

impl Schedule {
    /// No scheduling (the `direct` and `residual` modes).
    pub fn none() -> Self {
        Self {
            knobs: Vec::new(),
            range: 1.0,
            ln_range: 0.0,
        }
    }

    /// Resolves `config` for `baseline`: every name must be a parameter of
    /// its section that the baseline uses, listed once, and the range must
    /// exceed 1.
    pub fn new(config: &ScheduleConfig, baseline: &Baseline) -> Result<Self> {
        if !(config.range.is_finite() && config.range > 1.0 && config.range <= 1e6) {
            return Err(invalid(
                "schedule.range",
                config.range,
                "must be in (1, 1e6]",
            ));
        }
        let observer: Vec<String> = match &config.observer {
            Some(names) => names.clone(),
            None => vec!["bandwidth".to_owned()],
        };
        let law: Vec<String> = match &config.law {
            Some(names) => names.clone(),
            None => default_law(baseline)
                .into_iter()
                .map(str::to_owned)
                .collect(),
        };
        let mut knobs: Vec<Knob> = Vec::new();
        for (section, names) in [
            (Section::Observer, &observer),
            (Section::Law, &law),
            (Section::Limiter, &config.limiter),
        ] {
            for name in names {
                let field = format!("schedule.{}", section.name());
                let knob = if section == Section::Observer && name == "bandwidth" {
                    Knob::Bandwidth
                } else {
                    let key = format!("{}.{name}", section.name());
                    let p = Param::from_key(&key).ok_or_else(|| {
                        invalid(
                            &field,
                            format!("{name:?}"),
                            &format!("must name {} parameters: {}", section.name(), {
                                let mut names: Vec<&str> = Param::ALL
                                    .iter()
                                    .filter(|p| p.section() == section)
                                    .map(|p| p.name())
                                    .collect();
                                if section == Section::Observer {
                                    names.push("bandwidth");
                                }
                                names.join(", ")
                            }),
                        )
                    })?;
                    Knob::Param(p)
                };
                let unused = knob.scales().all(|(p, _)| !baseline.uses(p));
                if unused {
                    return Err(invalid(
                        &field,
                        format!("{name:?}"),
                        &format!(
                            "is not a parameter of the baseline {}",
                            baseline.config().name()
                        ),
                    ));
                }
                if knobs.contains(&knob) {
                    return Err(invalid(&field, format!("{name:?}"), "is listed twice"));
                }
                knobs.push(knob);
            }
        }
        if knobs.is_empty() {
            return Err(invalid("schedule", "{}", "schedules no parameter"));
        }
        Ok(Self {
            knobs,
            range: config.range,
            ln_range: ln(config.range),
        })
    }

    /// The scheduled quantities, in action order.
    pub fn knobs(&self) -> &[Knob] {
        &self.knobs
    }

    /// Their keys, in action order.
    pub fn keys(&self) -> Vec<String> {
        self.knobs.iter().map(|k| k.key()).collect()
    }

    /// The range `R`.
    pub fn range(&self) -> f64 {
        self.range
    }

    /// Whether it schedules nothing.
    pub fn is_empty(&self) -> bool {
        self.knobs.is_empty()
    }

    /// The factor of the action component `a ∈ [−1, 1]`: `exp(a ln R)`,
    /// clamped to `[1/R, R]`; exactly 1 for `a = 0`.
    #[inline]
    pub fn factor(&self, a: f64) -> f64 {
        if a == 0.0 {
            1.0
        } else {
            exp(a * self.ln_range).clamp(1.0 / self.range, self.range)
        }
    }

    /// `base` with the scheduled parameters scaled by the factors of
    /// `actions`: two per knob (joint 1, joint 2), in knob order.
    #[inline]
    pub fn apply(&self, base: &Gains, actions: &[f64]) -> Gains {
        let mut gains = *base;
        for (k, knob) in self.knobs.iter().enumerate() {
            for j in 0..2 {
                let f = self.factor(actions[2 * k + j]);
                for (p, power) in knob.scales() {
                    let mut v = gains.get(p);
                    v[j] *= match power {
                        1 => f,
                        2 => f * f,
                        _ => f * f * f,
                    };
                    gains.set(p, v);
                }
            }
        }
        gains
    }

    /// Checks that every scheduled value stays in its parameter's domain
    /// whatever the factors, for base values in `[lo, hi]` (per parameter);
    /// `what` names where the base values come from.
    pub fn check_corners(&self, lo: &Gains, hi: &Gains, what: &str) -> Result<()> {
        for knob in &self.knobs {
            for (p, power) in knob.scales() {
                let r = self.range.powi(power);
                for j in 0..2 {
                    for v in [lo.get(p)[j] / r, hi.get(p)[j] * r] {
                        if !p.admits(v) {
                            return Err(invalid(
                                &format!("schedule.{}", knob.key()),
                                v,
                                &format!(
                                    "the schedule's range {} takes {what} {}[{j}] to this value, \
                                     outside its domain: {}",
                                    self.range,
                                    p.key(),
                                    p.domain_text()
                                ),
                            ));
                        }
                    }
                }
            }
        }
        Ok(())
    }
}

/// Parameter values by key (`law.k1` → joint 1, joint 2).
pub type NamedValues = Vec<(String, [f64; 2])>;

/// `base` with the named parameters (`law.k1` → joint 1, joint 2) set: every
/// key must be a parameter `baseline` uses and every value in its domain;
/// errors name `<field>.<key>`.
pub fn with_values(
    base: &Gains,
    baseline: &Baseline,
    values: &[(String, [f64; 2])],
    field: &str,
) -> Result<Gains> {
    let mut gains = *base;
    for (key, v) in values {
        let field = format!("{field}.{key}");
        let p = Param::from_key(key)
            .filter(|&p| baseline.uses(p))
            .ok_or_else(|| {
                let used: Vec<String> = Param::ALL
                    .into_iter()
                    .filter(|&p| baseline.uses(p))
                    .map(Param::key)
                    .collect();
                invalid(
                    &field,
                    format!("{v:?}"),
                    &format!(
                        "is not a parameter of the baseline {}; it has: {}",
                        baseline.config().name(),
                        used.join(", ")
                    ),
                )
            })?;
        for (j, x) in v.iter().enumerate() {
            if !p.admits(*x) {
                return Err(invalid(&format!("{field}[{j}]"), x, &p.domain_text()));
            }
        }
        gains.set(p, *v);
    }
    Ok(gains)
}

/// Per-episode uniform ranges of controller parameters, resolved: each
/// joint's value is drawn on its own, in [`Param`] order.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ControllerRanges(pub Vec<(Param, Range)>);

impl ControllerRanges {
    /// Resolves `ranges` (`section.name` → `[lo, hi]`) for `baseline`.
    pub fn new(ranges: &BTreeMap<String, Range>, baseline: &Baseline) -> Result<Self> {
        let mut out = Vec::new();
        for (key, &r) in ranges {
            let field = format!("randomize.controller.{key}");
            let p = Param::from_key(key).ok_or_else(|| {
                invalid(
                    "randomize.controller",
                    format!("{key:?}"),
                    &format!(
                        "must name controller parameters: {}",
                        Param::ALL.map(Param::key).join(", ")
                    ),
                )
            })?;
            if !baseline.uses(p) {
                return Err(invalid(
                    &field,
                    format!("{r:?}"),
                    &format!(
                        "is not a parameter of the baseline {}",
                        baseline.config().name()
                    ),
                ));
            }
            if r[0] > r[1] {
                return Err(invalid(
                    &field,
                    format!("{r:?}"),
                    "must be [lo, hi] with lo <= hi",
                ));
            }
            for v in r {
                if !p.admits(v) {
                    return Err(invalid(&field, v, &p.domain_text()));
                }
            }
            out.push((p, r));
        }
        out.sort_by_key(|(p, _)| *p);
        Ok(Self(out))
    }

    /// The lowest and highest values of every parameter over the ranges,
    /// `base` elsewhere.
    pub fn corners(&self, base: &Gains) -> (Gains, Gains) {
        let (mut lo, mut hi) = (*base, *base);
        for &(p, r) in &self.0 {
            lo.set(p, [r[0]; 2]);
            hi.set(p, [r[1]; 2]);
        }
        (lo, hi)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gftsmc() -> Baseline {
        Baseline::from_name("fteso-gftsmc").unwrap()
    }

    #[test]
    fn the_default_schedule_fits_the_baseline() {
        let s = Schedule::new(&ScheduleConfig::default(), &gftsmc()).unwrap();
        assert_eq!(
            s.keys(),
            ["observer.bandwidth", "law.k1", "law.psi", "law.varpi"]
        );
        let ftsmc = Baseline::from_name("fteso-ftsmc").unwrap();
        let s = Schedule::new(&ScheduleConfig::default(), &ftsmc).unwrap();
        assert_eq!(s.keys()[1], "law.k2");
        let pid = Baseline::from_name("none-pid").unwrap();
        let s = Schedule::new(&ScheduleConfig::default(), &pid).unwrap();
        assert_eq!(
            s.keys(),
            ["observer.bandwidth", "law.kp", "law.ki", "law.kd"]
        );
    }

    #[test]
    fn bad_schedules_are_refused_naming_the_field() {
        let cases = [
            (
                ScheduleConfig {
                    law: Some(vec!["gain".into()]),
                    ..Default::default()
                },
                "`schedule.law` = \"gain\"",
            ),
            (
                ScheduleConfig {
                    range: 1.0,
                    ..Default::default()
                },
                "`schedule.range` = 1",
            ),
            (
                ScheduleConfig {
                    law: Some(vec!["kp".into()]),
                    ..Default::default()
                },
                "not a parameter of the baseline fteso-gftsmc",
            ),
            (
                ScheduleConfig {
                    observer: Some(vec!["k1".into(), "k1".into()]),
                    ..Default::default()
                },
                "listed twice",
            ),
            (
                ScheduleConfig {
                    observer: Some(vec![]),
                    law: Some(vec![]),
                    ..Default::default()
                },
                "schedules no parameter",
            ),
        ];
        for (config, want) in cases {
            let msg = Schedule::new(&config, &gftsmc()).unwrap_err().to_string();
            assert!(msg.contains(want), "{msg}");
        }
        // SMC has no terminal gain; the unlimited baseline no limiter.
        let smc = Baseline::from_name("fteso-smc").unwrap();
        let config = ScheduleConfig {
            law: Some(vec!["k2".into()]),
            ..Default::default()
        };
        assert!(Schedule::new(&config, &smc).is_err());
        let unlimited = Baseline::from_name("fteso-gftsmc-unlimited").unwrap();
        let config = ScheduleConfig {
            limiter: vec!["mu".into()],
            ..Default::default()
        };
        assert!(Schedule::new(&config, &unlimited).is_err());
        assert!(Schedule::new(&config, &gftsmc()).is_ok());
    }

    #[test]
    fn factors_span_the_range_and_zero_is_exactly_one() {
        let s = Schedule::new(&ScheduleConfig::default(), &gftsmc()).unwrap();
        assert_eq!(s.factor(0.0), 1.0);
        // The ends are clamped into [1/R, R].
        assert!(s.factor(1.0) <= 4.0 && 4.0 - s.factor(1.0) < 1e-15);
        assert!(s.factor(-1.0) >= 0.25 && s.factor(-1.0) - 0.25 < 1e-16);
        assert!((s.factor(0.5) - 2.0).abs() < 1e-15);
        let base = *gftsmc().gains();
        assert_eq!(s.apply(&base, &[0.0; 8]), base);
        let g = s.apply(&base, &[0.5, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0]);
        // Bandwidth ω = 2 on joint 1: k1 · 2, k2 · 4, k3 · 8; joint 2 untouched.
        let k = |p| g.get(p);
        assert!((k(Param::ObserverK1)[0] / 180.0 - 2.0).abs() < 1e-14);
        assert!((k(Param::ObserverK2)[0] / 16_880.0 - 4.0).abs() < 1e-14);
        assert!((k(Param::ObserverK3)[0] / 30_000.0 - 8.0).abs() < 1e-14);
        assert_eq!(k(Param::ObserverK3)[1], 30_000.0);
        assert_eq!(k(Param::K1)[0], 60.0);
        assert!((k(Param::K1)[1] - 15.0).abs() < 1e-13);
    }

    #[test]
    fn corners_outside_the_domain_are_refused() {
        let config = ScheduleConfig {
            law: Some(vec!["k1".into()]),
            range: 1e4,
            ..Default::default()
        };
        let s = Schedule::new(&config, &gftsmc()).unwrap();
        let base = *gftsmc().gains();
        // k1 = 60 · 1e4 = 6e5 > 1e5; k3 = 3e4 · 1e12 is beyond its domain too.
        let msg = s
            .check_corners(&base, &base, "the config's")
            .unwrap_err()
            .to_string();
        assert!(msg.contains("schedule.observer.bandwidth"), "{msg}");
    }

    #[test]
    fn controller_ranges_are_checked() {
        let b = gftsmc();
        let mut ranges = BTreeMap::new();
        ranges.insert("law.varpi".to_owned(), [40.0, 120.0]);
        ranges.insert("observer.k1".to_owned(), [100.0, 200.0]);
        let r = ControllerRanges::new(&ranges, &b).unwrap();
        assert_eq!(r.0[0].0, Param::ObserverK1);
        let (lo, hi) = r.corners(b.gains());
        assert_eq!(
            (lo.get(Param::Varpi), hi.get(Param::Varpi)),
            ([40.0; 2], [120.0; 2])
        );
        for (key, range, want) in [
            ("law.gain", [1.0, 2.0], "randomize.controller"),
            ("law.kp", [1.0, 2.0], "not a parameter"),
            ("law.psi", [3.0, 2.0], "lo <= hi"),
            ("law.k1", [-1.0, 2.0], "`randomize.controller.law.k1` = -1"),
        ] {
            let ranges = BTreeMap::from([(key.to_owned(), range)]);
            let msg = ControllerRanges::new(&ranges, &b).unwrap_err().to_string();
            assert!(msg.contains(want), "{msg}");
        }
    }
}
