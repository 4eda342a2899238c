//! `[truth]`: the plant as built, where it differs from the nominal plant
//! every other node is designed for.
//!
//! A `[truth]` table (in the configuration, the scenario, or as `--set
//! truth.<table>.<key>=VALUE`) overrides keys of the physics tables for the
//! plant alone. The estimator, both loops, the allocator and the supervisor
//! keep the nominal values: that is what a real platform does to the
//! software that flies it. A key of `[truth]` must be a key of the nominal
//! configuration, so a misspelt one is an error, not a truth equal to the
//! nominal.

/// The tables the plant's truth may override.
pub const TRUTH_TABLES: [&str; 6] = [
    "platform",
    "actuators",
    "cables",
    "sensor_geometry",
    "sensor_noise",
    "environment",
];

/// Why a `[truth]` key was refused: the key (from `truth.`) and the reason.
pub(super) type Refused = (String, String);

/// Check every key of `truth` against the nominal configuration table `cfg`:
/// a table of [`TRUTH_TABLES`], and a key the nominal table has, with a
/// value of the same kind (a table for a table).
pub(super) fn check_keys(truth: &toml::Table, cfg: &toml::Table) -> Result<(), Refused> {
    for (table, value) in truth {
        let key = format!("truth.{table}");
        if !TRUTH_TABLES.contains(&table.as_str()) {
            return Err((
                key,
                format!(
                    "the plant's truth overrides only {}",
                    TRUTH_TABLES.join(", ")
                ),
            ));
        }
        match (value, cfg.get(table)) {
            (toml::Value::Table(t), Some(toml::Value::Table(nominal))) => {
                check_within(t, nominal, &key)?
            }
            _ => return Err((key, "must be a table".into())),
        }
    }
    Ok(())
}

fn check_within(truth: &toml::Table, nominal: &toml::Table, at: &str) -> Result<(), Refused> {
    for (k, v) in truth {
        let key = format!("{at}.{k}");
        match (v, nominal.get(k)) {
            (_, None) => return Err((key, "no such key in the nominal configuration".into())),
            (toml::Value::Table(t), Some(toml::Value::Table(n))) => check_within(t, n, &key)?,
            (toml::Value::Table(_), Some(_)) | (_, Some(toml::Value::Table(_))) => {
                return Err((key, "a table in one, a value in the other".into()))
            }
            _ => {}
        }
    }
    Ok(())
}

/// Set `truth.<path>` in `truth` to `value`, making the tables on the way:
/// the nominal key must exist (checked later by [`check_keys`]).
pub(super) fn set(truth: &mut toml::Table, path: &str, value: toml::Value) -> Result<(), String> {
    let parts: Vec<&str> = path.split('.').collect();
    let Some((last, tables)) = parts.split_last() else {
        return Err("empty key".into());
    };
    let mut t = truth;
    for p in tables {
        let entry = t
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        t = match entry {
            toml::Value::Table(next) => next,
            _ => return Err(format!("truth.{p} is a value, not a table")),
        };
    }
    t.insert(last.to_string(), value);
    Ok(())
}

#[cfg(test)]
mod tests {
    use crate::config::{Loaded, Source};
    use crate::sim::{NodeSpecs, RunOptions};

    fn load(scenario: &Source, sets: &[&str]) -> Result<Loaded, String> {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        Loaded::load(&Source::paper(), scenario, &sets).map_err(|e| e.to_string())
    }

    fn table2() -> Source {
        Source::scenario("table2").unwrap()
    }

    fn specs(l: &Loaded) -> NodeSpecs {
        let opts = RunOptions {
            control_on: true,
            seed: 1,
        };
        NodeSpecs::new(l, opts).unwrap()
    }

    fn json<T: serde::Serialize>(v: &T) -> String {
        serde_json::to_string(v).unwrap()
    }

    #[test]
    fn a_truth_key_changes_the_plant_and_nothing_else() {
        let nominal = load(&table2(), &[]).unwrap();
        let stiff = load(
            &table2(),
            &["truth.cables.stiffness_n_per_m=[390.0, 390.0, 390.0]"],
        )
        .unwrap();
        assert_eq!(stiff.truth.cables.stiffness_n_per_m, [390.0; 3]);
        assert_eq!(stiff.config.cables.stiffness_n_per_m, [300.0; 3]);
        let (a, b) = (specs(&nominal), specs(&stiff));
        assert_ne!(json(&a.plant), json(&b.plant));
        assert_eq!(json(&a.estimator), json(&b.estimator));
        assert_eq!(json(&a.controller), json(&b.controller));
        assert_eq!(json(&a.supervisor), json(&b.supervisor));
        assert_eq!(json(&a.allocator), json(&b.allocator));
        assert_eq!(json(&a.clock), json(&b.clock));
        // Without [truth] the plant is the nominal one.
        assert_eq!(json(&a.plant.params), json(&a.controller.params));
    }

    #[test]
    fn each_coils_force_constant_is_a_truth_key() {
        let l = load(
            &table2(),
            &["truth.actuators.force_constant_scale=[1.05, 0.95, 1, 1, 1, 1, 1, 1.02]"],
        )
        .unwrap();
        let sp = specs(&l);
        assert_eq!(sp.plant.params.actuators.force_constant_scale[0], 1.05);
        assert_eq!(sp.plant.params.actuators.force_constant_scale[7], 1.02);
        assert_eq!(sp.allocator.params.actuators.force_constant_scale, [1.0; 8]);
        assert_eq!(
            sp.controller.params.actuators.force_constant_scale,
            [1.0; 8]
        );
        let e = load(&table2(), &["truth.actuators.force_constant_scale=[1, 1]"]).unwrap_err();
        assert!(e.contains("truth.actuators.force_constant_scale"), "{e}");
    }

    /// The force constant's profile in the gap is the plant's alone: the
    /// allocator and the controllers keep the nominal (they are linear
    /// about the centre). A truth that would reverse a coil is refused at
    /// its truth key.
    #[test]
    fn the_force_constant_profile_is_a_truth_key() {
        let l = load(
            &table2(),
            &[
                "truth.actuators.force_constant_gradient_per_m=[0.8, -0.8, 0, 0, 0, 0, 0, 0.5]",
                "truth.actuators.force_constant_curvature_per_m2=-1000",
            ],
        )
        .unwrap();
        let sp = specs(&l);
        let a = &sp.plant.params.actuators;
        assert_eq!(a.force_constant_gradient_per_m[1], -0.8);
        assert_eq!(a.force_constant_curvature_per_m2, -1000.0);
        for nominal in [
            &sp.allocator.params.actuators,
            &sp.controller.params.actuators,
        ] {
            assert_eq!(nominal.force_constant_gradient_per_m, [0.0; 8]);
            assert_eq!(nominal.force_constant_curvature_per_m2, -800.0);
        }
        assert_eq!(l.params.force_constant_curvature_per_m2, -800.0);
        let e = load(
            &table2(),
            &["truth.actuators.force_constant_gradient_per_m=[300, 0, 0, 0, 0, 0, 0, 0]"],
        )
        .unwrap_err();
        assert!(
            e.contains("truth.actuators.force_constant_gradient_per_m"),
            "{e}"
        );
        let e = load(
            &table2(),
            &["actuators.force_constant_curvature_per_m2=-5e4"],
        )
        .unwrap_err();
        assert!(
            e.contains("actuators.force_constant_curvature_per_m2"),
            "{e}"
        );
    }

    #[test]
    fn sensor_mounting_errors_are_truth_keys() {
        let l = load(
            &table2(),
            &["truth.sensor_geometry.psd_axis_error_deg=[[0,0,0.5],[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0.5]]"],
        )
        .unwrap();
        let sp = specs(&l);
        assert_eq!(
            sp.plant.sensor_geometry.psd_axis_error_deg[7],
            [0.0, 0.0, 0.5]
        );
        assert_eq!(
            sp.estimator.sensor_geometry.psd_axis_error_deg,
            [[0.0; 3]; 8]
        );
        let plant = sp.plant.sensor_geometry.to_si().unwrap();
        let estimator = sp.estimator.sensor_geometry.to_si().unwrap();
        assert_ne!(plant.psd_axis[0], estimator.psd_axis[0]);
        assert_eq!(plant.psd_axis[1], estimator.psd_axis[1]);
        let e = load(
            &table2(),
            &["truth.sensor_geometry.base_accel_position_error_mm=[[0,0,30],[0,0,0],[0,0,0]]"],
        )
        .unwrap_err();
        assert!(
            e.contains("truth.sensor_geometry.base_accel_position_error_mm"),
            "{e}"
        );
    }

    #[test]
    fn a_truth_table_in_a_scenario_file_is_the_plants() {
        let s = Source {
            name: "s.toml".into(),
            text: "duration_s = 1.0\nanalysis_window_s = [0.0, 1.0]\n\
                   [truth.platform]\nmass_kg = 16.5\n\
                   [truth.sensor_noise]\naccel_bias_sigma_ug = 0.0\n"
                .into(),
        };
        let l = load(&s, &["truth.platform.mass_kg=16.4"]).unwrap();
        // The --set is on top of the file's truth, the nominal untouched.
        assert_eq!(l.truth.platform.mass_kg, 16.4);
        assert_eq!(l.config.platform.mass_kg, 16.0);
        assert_eq!(l.truth.sensor_noise.accel_bias_sigma_ug, 0.0);
        assert_ne!(l.config.sensor_noise.accel_bias_sigma_ug, 0.0);
        let sp = specs(&l);
        assert_eq!(sp.plant.params.platform.mass_kg, 16.4);
        assert_eq!(sp.controller.params.platform.mass_kg, 16.0);
    }

    #[test]
    fn truth_keys_the_nominal_lacks_are_errors_that_name_them() {
        for (set, key, why) in [
            (
                "truth.cables.stifness_n_per_m=1",
                "truth.cables.stifness_n_per_m",
                "no such key",
            ),
            (
                "truth.control.rate_hz=1000",
                "truth.control",
                "overrides only",
            ),
            ("truth.platform=3", "truth.platform", "must be a table"),
            (
                "truth.platform.mass_kg.x=3",
                "truth.platform.mass_kg",
                "a table in one",
            ),
        ] {
            let e = load(&table2(), &[set]).unwrap_err();
            assert!(e.contains(key) && e.contains(why), "{set}: {e}");
        }
    }

    #[test]
    fn a_bad_truth_value_is_an_error_at_its_truth_key() {
        let e = load(&table2(), &["truth.platform.mass_kg=-16"]).unwrap_err();
        assert!(e.contains("truth.platform.mass_kg"), "{e}");
        let e = load(&table2(), &["truth.cables.damping_n_s_per_m=\"soft\""]).unwrap_err();
        assert!(e.contains("truth.cables.damping_n_s_per_m"), "{e}");
        let s = Source {
            name: "s.toml".into(),
            text: "duration_s = 1.0\nanalysis_window_s = [0.0, 1.0]\ntruth = 3\n".into(),
        };
        let e = load(&s, &[]).unwrap_err();
        assert!(e.contains("s.toml") && e.contains("truth"), "{e}");
    }
}
