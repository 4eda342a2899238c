//! `[dispersions]`: how far the plant as built may differ from the nominal
//! one, and a seeded draw of one such plant as `truth.*` settings.
//!
//! Every tolerance is bounded: a draw takes each dispersed quantity
//! independently and uniformly within ± its tolerance of the nominal value
//! (the amplifier lag within its range). A draw is a list of
//! `truth.<table>.<key>=VALUE` strings, values printed so they parse back to
//! the same bits, so the `--set` line of any drawn run reproduces it
//! exactly. Defaults and their reasons: `docs/montecarlo.md`.

use rand::Rng;
use serde::{Deserialize, Serialize};

use super::ConfigFile;

/// `[dispersions]` of `config/paper.toml`. Relative tolerances are
/// fractions (0.03 = ±3 %).
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct DispersionsFile {
    /// Platform mass, relative.
    pub mass_rel: f64,
    /// Each diagonal entry of the inertia tensor, relative (the products of
    /// inertia are kept).
    pub inertia_rel: f64,
    /// Each axis of the centre-of-mass offset (mm).
    pub com_offset_mm: f64,
    /// Each axis of the cable stiffness, relative.
    pub cable_stiffness_rel: f64,
    /// Each axis of the cable damping, relative.
    pub cable_damping_rel: f64,
    /// Each coil's force constant, relative.
    pub force_constant_rel: f64,
    /// Each axis of each sensor's mounting position (mm): platform and base
    /// accelerometers and PSDs.
    pub sensor_position_mm: f64,
    /// Each component of each channel's axis error (deg).
    pub sensor_axis_deg: f64,
    /// Each component of each PSD channel's axis error (deg), apart from
    /// the accelerometers': a PSD head may be aligned against gravity after
    /// assembly (docs/ground.md: on the ground a PSD axis error is a tilt
    /// misread per metre of translation). Absent (older files): 0.5, as
    /// `sensor_axis_deg`'s default. Drawn only where `sensor_axis_deg` > 0.
    #[serde(default = "default_psd_axis_deg")]
    pub psd_axis_deg: f64,
    /// The amplifier's first-order lag is drawn in this range (s).
    pub amplifier_time_constant_s: [f64; 2],
    /// Each coil's force-constant gradient γ_a (1/m), drawn within ± this
    /// of the nominal (`[actuators] force_constant_gradient_per_m`): a coil
    /// assembled off the centre of its gap's profile. Drawn after every
    /// other key, so adding it changed no other key's draw for a seed.
    /// Absent (older files): 0.8, the documented default.
    #[serde(default = "default_force_constant_gradient_per_m")]
    pub force_constant_gradient_per_m: f64,
}

fn default_psd_axis_deg() -> f64 {
    0.5
}

/// A coil assembled 0.5 mm off centre on the −800 /m² profile of
/// `config/paper.toml`: 2·800·5e-4 = 0.8 /m (`docs/montecarlo.md`).
fn default_force_constant_gradient_per_m() -> f64 {
    0.8
}

/// The largest gradient tolerance (1/m): 50 /m is 25 % of the force
/// constant at 5 mm, far beyond any assembly error; the drawn truth is
/// checked again against its clearance and curvature when loaded.
const MAX_FORCE_CONSTANT_GRADIENT_PER_M: f64 = 50.0;

impl Default for DispersionsFile {
    /// The documented defaults (`docs/montecarlo.md`); `config/paper.toml`
    /// states the same values (a test holds them equal). Recordings made
    /// before `[dispersions]` existed load with these.
    fn default() -> Self {
        DispersionsFile {
            mass_rel: 0.03,
            inertia_rel: 0.10,
            com_offset_mm: 2.0,
            cable_stiffness_rel: 0.30,
            cable_damping_rel: 0.50,
            force_constant_rel: 0.05,
            sensor_position_mm: 0.5,
            sensor_axis_deg: 0.5,
            psd_axis_deg: default_psd_axis_deg(),
            amplifier_time_constant_s: [1e-4, 1e-3],
            force_constant_gradient_per_m: default_force_constant_gradient_per_m(),
        }
    }
}

/// A refused tolerance: its key under `dispersions.` and why.
pub type Refused = (&'static str, &'static str);

impl DispersionsFile {
    /// Every tolerance finite and within what keeps a drawn plant physical.
    pub fn validate(&self) -> Result<(), Refused> {
        let relative = [
            ("mass_rel", self.mass_rel),
            ("inertia_rel", self.inertia_rel),
            ("cable_stiffness_rel", self.cable_stiffness_rel),
            ("cable_damping_rel", self.cable_damping_rel),
            ("force_constant_rel", self.force_constant_rel),
        ];
        for (key, v) in relative {
            if !(v.is_finite() && (0.0..1.0).contains(&v)) {
                return Err((key, "must be a fraction in [0, 1): 0.03 is ±3 %"));
            }
        }
        // A drawn error's length is at most √3 times the tolerance, and must
        // stay within what the sensor geometry accepts.
        let root3 = 3f64.sqrt();
        let lengths = [
            ("com_offset_mm", self.com_offset_mm, 20.0),
            (
                "sensor_position_mm",
                self.sensor_position_mm,
                model::sensors::MAX_POSITION_ERROR_MM / root3,
            ),
            (
                "sensor_axis_deg",
                self.sensor_axis_deg,
                model::sensors::MAX_AXIS_ERROR_DEG / root3,
            ),
            (
                "psd_axis_deg",
                self.psd_axis_deg,
                model::sensors::MAX_AXIS_ERROR_DEG / root3,
            ),
        ];
        for (key, v, max) in lengths {
            if !(v.is_finite() && (0.0..=max).contains(&v)) {
                return Err((key, "must be finite, ≥ 0 and small (com ≤ 20 mm, sensor position ≤ 11.5 mm, axis ≤ 5.7°)"));
            }
        }
        let [lo, hi] = self.amplifier_time_constant_s;
        if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && lo <= hi && hi <= 0.1) {
            return Err((
                "amplifier_time_constant_s",
                "must be [low, high] with 0 < low ≤ high ≤ 0.1 s",
            ));
        }
        let g = self.force_constant_gradient_per_m;
        if !(g.is_finite() && (0.0..=MAX_FORCE_CONSTANT_GRADIENT_PER_M).contains(&g)) {
            return Err((
                "force_constant_gradient_per_m",
                "must be finite, ≥ 0 and ≤ 50 /m",
            ));
        }
        Ok(())
    }

    /// One plant as built, drawn from `rng` around the nominal `nominal`: the
    /// `truth.*` settings that make it. A zero tolerance draws nothing (the
    /// key stays nominal); the order of the draws is fixed, so a seed gives
    /// the same plant on every machine.
    pub fn draw(&self, nominal: &ConfigFile, rng: &mut impl Rng) -> Vec<String> {
        let mut sets = Vec::new();
        let mut unit = || rng.gen_range(-1.0..=1.0);
        let p = &nominal.platform;
        if self.mass_rel > 0.0 {
            let m = p.mass_kg * (1.0 + self.mass_rel * unit());
            sets.push(format!("truth.platform.mass_kg={}", num(m)));
        }
        if self.inertia_rel > 0.0 {
            let mut j = p.inertia_kg_mm2;
            for (i, row) in j.iter_mut().enumerate() {
                row[i] *= 1.0 + self.inertia_rel * unit();
            }
            sets.push(format!("truth.platform.inertia_kg_mm2={}", matrix(&j)));
        }
        if self.com_offset_mm > 0.0 {
            let c = p.com_offset_mm.map(|v| v + self.com_offset_mm * unit());
            sets.push(format!("truth.platform.com_offset_mm={}", row(&c)));
        }
        let c = &nominal.cables;
        if self.cable_stiffness_rel > 0.0 {
            let k = c
                .stiffness_n_per_m
                .map(|v| v * (1.0 + self.cable_stiffness_rel * unit()));
            sets.push(format!("truth.cables.stiffness_n_per_m={}", row(&k)));
        }
        if self.cable_damping_rel > 0.0 {
            let d = c
                .damping_n_s_per_m
                .map(|v| v * (1.0 + self.cable_damping_rel * unit()));
            sets.push(format!("truth.cables.damping_n_s_per_m={}", row(&d)));
        }
        let a = &nominal.actuators;
        if self.force_constant_rel > 0.0 {
            let s = a
                .force_constant_scale
                .map(|v| v * (1.0 + self.force_constant_rel * unit()));
            sets.push(format!("truth.actuators.force_constant_scale={}", row(&s)));
        }
        let [lo, hi] = self.amplifier_time_constant_s;
        if lo < hi || lo != a.amplifier_time_constant_s {
            let tau = lo + (hi - lo) * 0.5 * (1.0 + unit());
            sets.push(format!(
                "truth.actuators.amplifier_time_constant_s={}",
                num(tau)
            ));
        }
        let g = &nominal.sensor_geometry;
        let mut drawn = |tol: f64, base: &[[f64; 3]]| -> Vec<[f64; 3]> {
            base.iter().map(|r| r.map(|v| v + tol * unit())).collect()
        };
        if self.sensor_position_mm > 0.0 {
            let t = self.sensor_position_mm;
            for (key, base) in [
                (
                    "platform_accel_position_error_mm",
                    &g.platform_accel_position_error_mm[..],
                ),
                (
                    "base_accel_position_error_mm",
                    &g.base_accel_position_error_mm[..],
                ),
                ("psd_position_error_mm", &g.psd_position_error_mm[..]),
            ] {
                let m = drawn(t, base);
                sets.push(format!("truth.sensor_geometry.{key}={}", matrix(&m)));
            }
        }
        if self.sensor_axis_deg > 0.0 {
            let t = self.sensor_axis_deg;
            // The PSDs' draws are scaled, never skipped: the same seed draws
            // the same plant but for their size.
            let t_psd = self.psd_axis_deg;
            for (key, base, t) in [
                (
                    "platform_accel_axis_error_deg",
                    &g.platform_accel_axis_error_deg[..],
                    t,
                ),
                (
                    "base_accel_axis_error_deg",
                    &g.base_accel_axis_error_deg[..],
                    t,
                ),
                ("psd_axis_error_deg", &g.psd_axis_error_deg[..], t_psd),
            ] {
                let m = drawn(t, base);
                sets.push(format!("truth.sensor_geometry.{key}={}", matrix(&m)));
            }
        }
        // Last: a key added later must not shift the stream the keys above
        // are drawn from, or a seed would draw another plant than before.
        if self.force_constant_gradient_per_m > 0.0 {
            let t = self.force_constant_gradient_per_m;
            let g = a.force_constant_gradient_per_m.map(|v| v + t * unit());
            sets.push(format!(
                "truth.actuators.force_constant_gradient_per_m={}",
                row(&g)
            ));
        }
        sets
    }
}

/// A float as TOML that parses back to the same bits (Rust's `{:?}` is the
/// shortest round-trip form and always has a point or an exponent).
fn num(v: f64) -> String {
    format!("{v:?}")
}

fn row(v: &[f64]) -> String {
    let items: Vec<String> = v.iter().map(|x| num(*x)).collect();
    format!("[{}]", items.join(", "))
}

fn matrix(m: &[[f64; 3]]) -> String {
    let rows: Vec<String> = m.iter().map(|r| row(r)).collect();
    format!("[{}]", rows.join(", "))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{Loaded, Source};
    use rand::SeedableRng;

    fn nominal() -> Loaded {
        Loaded::load(&Source::paper(), &Source::scenario("table2").unwrap(), &[]).unwrap()
    }

    #[test]
    fn the_paper_configuration_states_the_documented_defaults() {
        assert_eq!(nominal().config.dispersions, DispersionsFile::default());
    }

    #[test]
    fn a_draw_stays_within_its_tolerances_and_loads_as_a_truth() {
        let n = nominal();
        let d = DispersionsFile::default();
        for seed in 0..20 {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let sets = d.draw(&n.config, &mut rng);
            let l = Loaded::load(
                &Source::paper(),
                &Source::scenario("table2").unwrap(),
                &sets,
            )
            .unwrap();
            let (t, c) = (&l.truth, &l.config);
            assert_eq!(
                format!("{c:?}"),
                format!("{:?}", n.config),
                "the nominal is untouched"
            );
            let rel = |a: f64, b: f64| (a / b - 1.0).abs();
            assert!(rel(t.platform.mass_kg, 16.0) <= 0.03 + 1e-12);
            for i in 0..3 {
                let j = (
                    t.platform.inertia_kg_mm2[i][i],
                    c.platform.inertia_kg_mm2[i][i],
                );
                assert!(rel(j.0, j.1) <= 0.10 + 1e-12);
                let k = (t.cables.stiffness_n_per_m[i], c.cables.stiffness_n_per_m[i]);
                assert!(rel(k.0, k.1) <= 0.30 + 1e-12);
                let com = t.platform.com_offset_mm[i] - c.platform.com_offset_mm[i];
                assert!(com.abs() <= 2.0 + 1e-12);
            }
            assert_eq!(
                t.platform.inertia_kg_mm2[0][1],
                c.platform.inertia_kg_mm2[0][1]
            );
            let tau = t.actuators.amplifier_time_constant_s;
            assert!((1e-4..=1e-3).contains(&tau), "{tau}");
            for e in t.sensor_geometry.psd_axis_error_deg.iter().flatten() {
                assert!(e.abs() <= 0.5);
            }
            for s in t.actuators.force_constant_scale {
                assert!((s - 1.0).abs() <= 0.05 + 1e-12);
            }
            let g = t.actuators.force_constant_gradient_per_m;
            assert!(g.iter().all(|g| g.abs() <= 0.8), "{g:?}");
            assert!(g.iter().any(|g| *g != 0.0));
            assert_eq!(c.actuators.force_constant_gradient_per_m, [0.0; 8]);
        }
    }

    #[test]
    fn a_seed_draws_the_same_plant_and_another_seed_another() {
        let n = nominal();
        let d = DispersionsFile::default();
        let draw = |seed| d.draw(&n.config, &mut rand_chacha::ChaCha8Rng::seed_from_u64(seed));
        assert_eq!(draw(7), draw(7));
        assert_ne!(draw(7), draw(8));
        // The strings parse back to the drawn bits: the value printed is the
        // value loaded.
        let sets = draw(7);
        let l = Loaded::load(
            &Source::paper(),
            &Source::scenario("table2").unwrap(),
            &sets,
        )
        .unwrap();
        let mass = sets[0].strip_prefix("truth.platform.mass_kg=").unwrap();
        assert_eq!(
            l.truth.platform.mass_kg.to_bits(),
            mass.parse::<f64>().unwrap().to_bits()
        );
    }

    #[test]
    fn the_psd_axis_tolerance_scales_the_psd_draws_alone() {
        // The same seed draws the same plant; only the PSD axis errors are
        // smaller, by the ratio of the tolerances.
        let n = nominal();
        let draw = |psd: f64| {
            let d = DispersionsFile {
                psd_axis_deg: psd,
                ..DispersionsFile::default()
            };
            d.draw(&n.config, &mut rand_chacha::ChaCha8Rng::seed_from_u64(3))
        };
        let (wide, narrow) = (draw(0.5), draw(0.05));
        assert_eq!(wide.len(), narrow.len());
        for (w, k) in wide.iter().zip(&narrow) {
            if w.starts_with("truth.sensor_geometry.psd_axis_error_deg=") {
                let parse = |s: &str| -> Vec<f64> {
                    let v = s.split_once('=').unwrap().1;
                    v.replace(['[', ']'], "")
                        .split(',')
                        .map(|x| x.trim().parse().unwrap())
                        .collect()
                };
                for (a, b) in parse(w).iter().zip(parse(k)) {
                    assert!((a * 0.1 - b).abs() < 1e-15, "{a} {b}");
                }
            } else {
                assert_eq!(w, k);
            }
        }
    }

    #[test]
    fn zero_tolerances_draw_nothing() {
        let n = nominal();
        let d = DispersionsFile {
            mass_rel: 0.0,
            inertia_rel: 0.0,
            com_offset_mm: 0.0,
            cable_stiffness_rel: 0.0,
            cable_damping_rel: 0.0,
            force_constant_rel: 0.0,
            sensor_position_mm: 0.0,
            sensor_axis_deg: 0.0,
            psd_axis_deg: 0.0,
            amplifier_time_constant_s: [5e-4, 5e-4],
            force_constant_gradient_per_m: 0.0,
        };
        let sets = d.draw(&n.config, &mut rand_chacha::ChaCha8Rng::seed_from_u64(1));
        assert!(sets.is_empty(), "{sets:?}");
    }

    #[test]
    fn bad_tolerances_are_errors_at_their_key() {
        for (set, key) in [
            ("dispersions.mass_rel=1.5", "dispersions.mass_rel"),
            (
                "dispersions.cable_damping_rel=-0.1",
                "dispersions.cable_damping_rel",
            ),
            (
                "dispersions.sensor_axis_deg=nan",
                "dispersions.sensor_axis_deg",
            ),
            (
                "dispersions.amplifier_time_constant_s=[1e-3, 1e-4]",
                "dispersions.amplifier_time_constant_s",
            ),
            (
                "dispersions.force_constant_gradient_per_m=-0.8",
                "dispersions.force_constant_gradient_per_m",
            ),
            (
                "dispersions.force_constant_gradient_per_m=inf",
                "dispersions.force_constant_gradient_per_m",
            ),
        ] {
            let e = Loaded::load(
                &Source::paper(),
                &Source::scenario("table2").unwrap(),
                &[set.to_string()],
            )
            .unwrap_err()
            .to_string();
            assert!(e.contains(key), "{set}: {e}");
        }
    }

    /// The gradient tolerance came after the other keys: with it the same
    /// seed draws every other key's value as without it (the stream the
    /// older keys take is unchanged), and one key more, the gradients,
    /// within ± the tolerance around the nominal 0.
    #[test]
    fn the_gradient_is_drawn_last_and_moves_no_other_draw() {
        let n = nominal();
        let draw = |tol: f64, seed: u64| {
            let d = DispersionsFile {
                force_constant_gradient_per_m: tol,
                ..DispersionsFile::default()
            };
            d.draw(&n.config, &mut rand_chacha::ChaCha8Rng::seed_from_u64(seed))
        };
        for seed in [1, 2, 9] {
            let (with, without) = (draw(0.8, seed), draw(0.0, seed));
            assert_eq!(with.len(), without.len() + 1);
            assert_eq!(with[..without.len()], without[..]);
            let last = with.last().unwrap();
            let v = last
                .strip_prefix("truth.actuators.force_constant_gradient_per_m=")
                .unwrap_or_else(|| panic!("{last}"));
            let g: Vec<f64> = v
                .replace(['[', ']'], "")
                .split(',')
                .map(|x| x.trim().parse().unwrap())
                .collect();
            assert_eq!(g.len(), 8);
            assert!(g.iter().all(|g| g.abs() <= 0.8), "{g:?}");
            // Twice the tolerance, the same unit draws: twice the gradients.
            let wide = draw(1.6, seed);
            let w: Vec<f64> = wide
                .last()
                .unwrap()
                .split_once('=')
                .unwrap()
                .1
                .replace(['[', ']'], "")
                .split(',')
                .map(|x| x.trim().parse().unwrap())
                .collect();
            for (a, b) in g.iter().zip(&w) {
                assert!((2.0 * a - b).abs() < 1e-15, "{a} {b}");
            }
        }
    }
}
