//! `pegrl study` end to end on untrained checkpoints: every scenario is evaluated and every
//! report file is written (the numbers themselves need trained agents).

use pegrl::sac::checkpoint::CheckpointInfo;
use pegrl::sac::{Backend, SacAgent, SacConfig};
use pegrl::sim::controller::ACTION_SIZE;
use pegrl::sim::task::OBSERVATION_SIZE;
use pegrl::study::scenarios::{self, StudyOptions};

#[test]
fn study_writes_table_json_and_charts_for_all_scenarios() {
    let dir = std::env::temp_dir().join(format!("pegrl-study-{}", std::process::id()));
    let ck = dir.join("checkpoints");
    std::fs::create_dir_all(&ck).unwrap();
    for (i, name) in [
        scenarios::UR5E_MODEL,
        scenarios::PANDA_MODEL,
        scenarios::FINETUNED_MODEL,
    ]
    .iter()
    .enumerate()
    {
        let agent = SacAgent::<Backend>::new(
            SacConfig::default(),
            OBSERVATION_SIZE,
            ACTION_SIZE,
            i as u64,
            &Default::default(),
        )
        .unwrap();
        agent
            .save(
                &ck.join(name),
                &CheckpointInfo {
                    env_name: "test".into(),
                    env_steps: 0,
                    task_config: String::new(),
                    recipe: None,
                    random_until: None,
                },
            )
            .unwrap();
    }
    let out = dir.join("results");
    let rows = scenarios::run_study(&StudyOptions {
        train: None,
        checkpoints: ck.clone(),
        out: out.clone(),
        episodes: 1,
        task: None,
        acting: Default::default(),
    })
    .unwrap();
    assert_eq!(
        rows.len(),
        9,
        "five scenarios and two scripted baselines on two arms"
    );
    assert!(rows.iter().all(|r| r.report.episodes == 1));
    let md = std::fs::read_to_string(out.join("study.md")).unwrap();
    assert_eq!(md.lines().count(), 2 + 9, "{md}");
    assert!(md.contains("UR5e model on Panda, zero-shot"));
    // The paper gives no figure for scenario 4: its paper columns are "–".
    let row4 = md.lines().find(|l| l.starts_with("| 4 |")).unwrap();
    assert!(row4.ends_with("| – | – |"), "{row4}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("study.json")).unwrap()).unwrap();
    assert_eq!(json.as_array().unwrap().len(), 9);
    for png in ["scenarios.png", "training_curves.png"] {
        assert!(
            std::fs::metadata(out.join(png)).unwrap().len() > 1000,
            "{png}"
        );
    }
    assert!(
        std::fs::read_to_string(out.join("arms.md"))
            .unwrap()
            .contains("panda")
    );
    // A missing checkpoint is a clear error, not a panic.
    std::fs::remove_file(ck.join(scenarios::PANDA_MODEL)).unwrap();
    let err = scenarios::run_study(&StudyOptions {
        train: None,
        checkpoints: ck,
        out,
        episodes: 1,
        task: None,
        acting: Default::default(),
    })
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("panda.mpk") && err.contains("not found"),
        "{err}"
    );
}
