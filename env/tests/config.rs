//! Presets, the TOML schema and validation.

use cranegym_env::{ActionAxes, CraneError, Dist, DriveKind, EnvConfig, PRESETS};

fn overrides(text: &str) -> Option<toml::Table> {
    Some(text.parse::<toml::Table>().expect("toml"))
}

fn message(result: Result<EnvConfig, CraneError>) -> String {
    result.expect_err("must be rejected").to_string()
}

#[test]
fn default_preset_equals_default() {
    let loaded = EnvConfig::load("polar_crane", None).expect("preset");
    assert_eq!(loaded, EnvConfig::default());
}

#[test]
fn every_preset_loads_and_validates() {
    for (name, _) in PRESETS {
        let config = EnvConfig::load(name, None).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(config.name, *name);
        assert!(!config.description.is_empty());
    }
    let kinematic = EnvConfig::load("polar_crane_kinematic", None).expect("preset");
    assert_eq!(kinematic.drives.kinds(), [DriveKind::Kinematic; 3]);
    assert_eq!(kinematic.crane, EnvConfig::default().crane);
    let tower = EnvConfig::load("tower_crane", None).expect("preset");
    assert_eq!(tower.crane.rail_radius, 50.0);
    assert!((tower.drives.slew.max_speed * 60.0 / (2.0 * std::f64::consts::PI) - 0.8).abs() < 1e-12);
}

#[test]
fn toml_round_trip() {
    let config = EnvConfig::load("tower_crane", None).expect("preset");
    let text = config.to_toml_string();
    assert_eq!(EnvConfig::from_toml_str(&text).expect("round trip"), config);
}

#[test]
fn overrides_merge_nested_and_dotted() {
    let config = EnvConfig::load(
        "polar_crane",
        overrides("\"task.time_limit\" = 60.0\n[crane]\npayload_mass = 150000\n[randomize]\nrope_min = { uniform = [1.5, 2.5] }"),
    )
    .expect("overrides");
    assert_eq!(config.task.time_limit, 60.0);
    assert_eq!(config.crane.payload_mass, 1.5e5);
    assert_eq!(config.randomize["rope_min"], Dist::Uniform { low: 1.5, high: 2.5 });
    assert_eq!(config.task.axes, ActionAxes::SlewTrolley);
}

#[test]
fn unknown_keys_are_rejected_with_the_expected_names() {
    let msg = message(EnvConfig::load("polar_crane", overrides("[crane]\npayload_mas = 1.0")));
    assert!(msg.contains("unknown field `payload_mas`") && msg.contains("payload_mass"), "{msg}");
    let msg = message(EnvConfig::load("polar_crane", overrides("[task]\nspeed = 1.0")));
    assert!(msg.contains("unknown field `speed`"), "{msg}");
    let msg = message(EnvConfig::load("polar_crane", overrides("[randomize]\nmass = 1.0")));
    assert!(msg.contains("unknown randomized parameter `mass`") && msg.contains("payload_mass"), "{msg}");
    let msg = message(EnvConfig::load("no_such_crane", None));
    assert!(msg.contains("unknown preset `no_such_crane`") && msg.contains("polar_crane"), "{msg}");
}

#[test]
fn invalid_values_name_the_field_value_and_range() {
    let cases = [
        ("[crane]\npayload_mass = -5.0", "crane.payload_mass", "-5"),
        ("[crane]\ntrolley_mass = 0.0", "crane.trolley_mass", "0"),
        ("[crane]\ntrolley_min = 20.0", "crane.trolley_max", "19"),
        ("[crane]\nrope_max = 1.0", "crane.rope_max", "1"),
        ("[sim]\ndt = 0.0", "sim.dt", "0"),
        ("[sim]\nsubsteps = 0", "sim.substeps", "0"),
        ("[drives.trolley]\nmax_speed = -1.0", "drives.trolley.max_speed", "-1"),
        ("[drives.slew]\ntime_constant = 0.001", "drives.slew.time_constant", "0.001"),
        ("[task.start]\nrope = { uniform = [1.0, 30.0] }", "task.start.rope", "[1, 30]"),
        ("[task.start]\ntrolley = { uniform = [6.0, 25.0] }", "task.start.trolley", "[6, 25]"),
        ("[task.target]\nrope_offset = 40.0", "task.target.rope_offset", "40"),
        ("[task]\nswing_limit = 2.0", "task.swing_limit", "2"),
        ("[randomize]\npayload_mass = { uniform = [5.0, 1.0] }", "randomize.payload_mass", "[5, 1]"),
        ("[randomize]\npayload_mass = { loguniform = [0.0, 1.0] }", "randomize.payload_mass", "0"),
        ("[randomize]\npayload_mass = { uniform = [-1.0, 1.0] }", "randomize.payload_mass", "-1"),
        ("[drives.hoist]\nkind = \"force\"\nmax_force = 1.0e5", "drives.hoist.max_force", "100000"),
    ];
    for (text, field, value) in cases {
        let msg = message(EnvConfig::load("polar_crane", overrides(text)));
        assert!(msg.contains(field) && msg.contains(value) && msg.contains("expected"), "{text}: {msg}");
    }
}

#[test]
fn distribution_syntax_errors_are_explained() {
    let msg = message(EnvConfig::load("polar_crane", overrides("[task.start]\nrope = { normal = [1.0, 2.0] }")));
    assert!(msg.contains("normal") && msg.contains("uniform"), "{msg}");
    let msg = message(EnvConfig::load("polar_crane", overrides("[task.start]\nrope = { uniform = [1.0] }")));
    assert!(msg.contains("[low, high]"), "{msg}");
    let msg = message(EnvConfig::load("polar_crane", overrides("[task.start]\nrope = \"long\"")));
    assert!(msg.contains("a number, or a table"), "{msg}");
}

#[test]
fn wrong_types_are_rejected() {
    // The parser's message quotes the offending line of the merged document
    // (key and value) and ends with the type it expected.
    let expect_config_error = |text: &str, line: &str, expected: &str| match EnvConfig::load("polar_crane", overrides(text)) {
        Err(CraneError::Config { source_name, message }) => {
            assert_eq!(source_name, " in polar_crane");
            assert!(message.lines().any(|l| l.ends_with(&format!("| {line}"))), "{message}");
            assert_eq!(message.lines().last(), Some(expected), "{message}");
        }
        other => panic!("expected a configuration error for {text:?}, got {other:?}"),
    };
    expect_config_error("[crane]\ngravity = \"9.81\"", "gravity = \"9.81\"", "invalid type: string \"9.81\", expected f64");
    expect_config_error(
        "[drives.slew]\nkind = \"hydraulic\"",
        "kind = \"hydraulic\"",
        "unknown variant `hydraulic`, expected `kinematic` or `force`",
    );
}
