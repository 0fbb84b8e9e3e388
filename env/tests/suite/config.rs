//! Presets, the TOML schema and validation.

use cranegym_env::{ActionAxes, CraneError, Dist, DriveKind, DriveParams, EnvConfig, PRESETS, ValidConfig};

fn overrides(text: &str) -> Option<toml::Table> {
    Some(text.parse::<toml::Table>().expect("toml"))
}

fn message(result: Result<ValidConfig, CraneError>) -> String {
    result.expect_err("must be rejected").to_string()
}

#[test]
fn default_preset_equals_default() {
    let loaded = EnvConfig::load("polar_crane", None).expect("preset");
    assert_eq!(*loaded, EnvConfig::default());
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
    // The overrides are checked against the schema on their own: the
    // parser's message names the value and the type it expected, then the
    // key path as the caller gave it (no line: the overrides are no text).
    let expect_config_error = |text: &str, path: &str, expected: &str| match EnvConfig::load("polar_crane", overrides(text)) {
        Err(CraneError::Config { source_name, message }) => {
            assert_eq!(source_name, " in the overrides");
            assert_eq!(message.lines().next(), Some(expected), "{message}");
            assert_eq!(message.lines().last(), Some(format!("in `{path}`").as_str()), "{message}");
        }
        other => panic!("expected a configuration error for {text:?}, got {other:?}"),
    };
    expect_config_error("[crane]\ngravity = \"9.81\"", "crane.gravity", "invalid type: string \"9.81\", expected f64");
    expect_config_error(
        "[drives.slew]\nkind = \"hydraulic\"",
        "drives.slew.kind",
        "unknown variant `hydraulic`, expected `kinematic` or `force`",
    );
}

/// A file of `text` named `name` in `dir`, a test's own temporary
/// directory, removed with it when the test ends.
fn write_file(dir: &tempfile::TempDir, name: &str, text: &str) -> String {
    let path = dir.path().join(name);
    std::fs::write(&path, text).expect("write the config file");
    path.to_str().expect("a UTF-8 temp path").to_owned()
}

/// The source and message of a configuration error.
fn config_error(result: Result<ValidConfig, CraneError>) -> (String, String) {
    match result {
        Err(CraneError::Config { source_name, message }) => (source_name, message),
        other => panic!("expected a configuration error, got {other:?}"),
    }
}

#[test]
fn a_typo_in_a_file_is_reported_at_the_files_own_line() {
    let dir = tempfile::tempdir().expect("a temporary directory");
    let path = write_file(&dir, "typo.toml", "base = \"polar_crane\"\n[task]\ntime_limt = 60\n");
    let (source, message) = config_error(EnvConfig::load(&path, None));
    assert_eq!(source, format!(" in `{path}`"));
    assert_eq!(message.lines().next(), Some("TOML parse error at line 3, column 1"), "{message}");
    assert!(message.contains("3 | time_limt = 60"), "{message}");
    assert!(message.contains("unknown field `time_limt`") && message.contains("`time_limit`"), "{message}");
    // The same document given as text.
    let (source, message) = config_error(EnvConfig::from_toml_str("base = \"polar_crane\"\n[task]\ntime_limt = 60\n"));
    assert_eq!(source, " in <string>");
    assert!(message.starts_with("TOML parse error at line 3, column 1"), "{message}");
}

#[test]
fn a_wrongly_typed_override_names_its_key_path_nested_or_dotted() {
    let nested = toml::Table::from_iter([("crane".to_owned(), toml::Value::Table(overrides("gravity = \"9.81\"").expect("toml")))]);
    let cases = [
        (nested, "crane.gravity", "\"9.81\""),
        (overrides("\"task.time_limit\" = \"x\"").expect("toml"), "task.time_limit", "\"x\""),
        (overrides("[task]\n\"reward.swing_weight\" = true").expect("toml"), "task.reward.swing_weight", "true"),
    ];
    for (layer, path, value) in cases {
        let (source, message) = config_error(EnvConfig::load("polar_crane", Some(layer)));
        assert_eq!(source, " in the overrides");
        assert!(message.contains(&format!("in `{path}`")) && message.contains(value) && message.contains("expected f64"), "{message}");
        assert!(!message.contains("polar_crane") && !message.contains("line"), "{message}");
    }
    let msg = message(EnvConfig::load("polar_crane", overrides("base = \"tower_crane\"")));
    assert!(msg.contains("`base`") && msg.contains("tower_crane") && msg.contains("no `base` in overrides"), "{msg}");
}

#[test]
fn an_error_in_a_base_chain_names_the_file_that_has_it() {
    let dir = tempfile::tempdir().expect("a temporary directory");
    let parent = write_file(&dir, "parent.toml", "base = \"polar_crane\"\n[crane]\n\ngravity = \"high\"\n");
    let child = write_file(&dir, "child.toml", &format!("base = {parent:?}\n[task]\ntime_limit = 30.0\n"));
    let (source, message) = config_error(EnvConfig::load(&child, None));
    assert_eq!(source, format!(" in `{parent}`"));
    assert!(message.starts_with("TOML parse error at line 4, column 11"), "{message}");
    assert!(message.contains("invalid type: string \"high\", expected f64"), "{message}");
    // With a valid parent, the child's own error names the child.
    let parent = write_file(&dir, "good-parent.toml", "base = \"polar_crane\"\n[crane]\ngravity = 9.8\n");
    let child = write_file(&dir, "bad-child.toml", &format!("base = {parent:?}\n[sim]\nsubsteps = \"two\"\n"));
    let (source, message) = config_error(EnvConfig::load(&child, None));
    assert_eq!(source, format!(" in `{child}`"));
    assert!(message.starts_with("TOML parse error at line 3, column 12"), "{message}");
    let missing = EnvConfig::load(&write_file(&dir, "no-base.toml", "base = \"no_such_preset\"\n"), None);
    assert!(matches!(&missing, Err(CraneError::UnknownName { name, .. }) if name == "no_such_preset"), "{missing:?}");
}

#[test]
fn a_file_over_a_base_loads_as_the_explicit_merge() {
    let dir = tempfile::tempdir().expect("a temporary directory");
    let text = "base = \"polar_crane\"\nname = \"mine\"\n[crane]\npayload_mass = 5.0e4\n[task]\ntime_limit = 30.0\n\
                [task.reward]\nswing_weight = 2.0\n[drives.slew]\nkind = \"kinematic\"\n[randomize]\nrope_min = { uniform = [2.0, 3.0] }\n";
    let loaded = EnvConfig::load(&write_file(&dir, "over-base.toml", text), None).expect("valid file");
    let mut expected = EnvConfig { name: "mine".to_owned(), ..EnvConfig::default() };
    expected.crane.payload_mass = 5.0e4;
    expected.task.time_limit = 30.0;
    expected.task.reward.swing_weight = 2.0;
    expected.drives.slew.kind = DriveKind::Kinematic;
    // The explicit payload mass drops the base's randomization of it.
    expected.randomize = [("rope_min".to_owned(), Dist::Uniform { low: 2.0, high: 3.0 })].into();
    assert_eq!(*loaded, expected);
    assert_eq!(EnvConfig::from_toml_str(text).expect("valid text"), loaded);
}

#[test]
fn a_partial_drive_table_takes_that_axis_defaults() {
    let config = EnvConfig::from_toml_str("[drives.hoist]\nkind = \"force\"\n[drives.slew]\nmax_speed = 0.01").expect("valid");
    assert_eq!(config.drives.hoist, DriveParams { kind: DriveKind::Force, ..DriveParams::default_hoist() });
    assert_eq!(config.drives.slew, DriveParams { max_speed: 0.01, ..DriveParams::default_slew() });
    assert_eq!(config.drives.trolley, DriveParams::default_trolley());
    let (_, message) = config_error(EnvConfig::from_toml_str("[drives.trolley]\nmax_sped = 1.0"));
    assert!(message.contains("line 2") && message.contains("unknown field `max_sped`") && message.contains("`max_speed`"), "{message}");
}
