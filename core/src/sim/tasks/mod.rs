//! The paper's five tasks on the simulated tabletop: seeded random object placement, the
//! demonstrator's plan (hand waypoints with what each part of the task is and whether it
//! genuinely needs precision), and the success predicate.
//!
//! Sizes are in metres, masses in kilograms. One file per task (`pick_and_place.rs`,
//! `push_cup.rs`, `tower_transfer.rs`, `plug_insertion.rs`, `table_sorting.rs`) holds its objects,
//! the demonstrator's plan and its success checks, and says what "precise" means there — the
//! ground truth the demonstrator records, never shown to a labeller. This module dispatches
//! on [`TaskKind`] and holds what they share: the layout, the legs, the monitor, the outcome.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::resample::Rates;
use crate::sim::scene::{ObjectSpec, Scene};

mod common;
mod pick_and_place;
mod plug_insertion;
mod push_cup;
mod table_sorting;
mod tower_transfer;

pub use pick_and_place::spill_acceleration_m_s2;

/// The five tasks of the paper.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TaskKind {
    PickAndPlace,
    PushCup,
    TowerTransfer,
    PlugInsertion,
    TableSorting,
}

impl TaskKind {
    pub const ALL: [TaskKind; 5] = [
        TaskKind::PickAndPlace,
        TaskKind::PushCup,
        TaskKind::TowerTransfer,
        TaskKind::PlugInsertion,
        TaskKind::TableSorting,
    ];

    pub fn name(self) -> &'static str {
        match self {
            TaskKind::PickAndPlace => "pick-and-place",
            TaskKind::PushCup => "push-cup",
            TaskKind::TowerTransfer => "tower-transfer",
            TaskKind::PlugInsertion => "plug-insertion",
            TaskKind::TableSorting => "table-sorting",
        }
    }

    /// The task description a labeller (or a VLM) is given.
    pub fn description(self) -> &'static str {
        match self {
            TaskKind::PickAndPlace => "Pick up the cup full of water and place it on the plate without spilling.",
            TaskKind::PushCup => "Push the cup until it touches the outside of the bowl, without pushing the bowl.",
            TaskKind::TowerTransfer => {
                "Move the tower of three stacked blocks onto the platform without knocking it over."
            }
            TaskKind::PlugInsertion => "Pick up the plug and insert it into the socket.",
            TaskKind::TableSorting => "Put the two fruits on the plate and the two containers into the basket.",
        }
    }

    /// The rates the paper used for this task (speed-up, maintain-speed).
    pub fn paper_rates(self) -> Rates {
        match self {
            TaskKind::PlugInsertion | TaskKind::TableSorting => Rates { speed_up: 3.0, maintain_speed: 1.0 },
            _ => Rates { speed_up: 4.0, maintain_speed: 2.0 },
        }
    }
}

impl std::str::FromStr for TaskKind {
    type Err = String;
    fn from_str(text: &str) -> Result<Self, String> {
        TaskKind::ALL.into_iter().find(|t| t.name() == text).ok_or_else(|| {
            let names: Vec<&str> = TaskKind::ALL.iter().map(|t| t.name()).collect();
            format!("unknown task `{text}` (expected one of: {})", names.join(", "))
        })
    }
}

/// A task's objects, placed for one seed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Layout {
    pub task: TaskKind,
    pub seed: u64,
    pub objects: Vec<ObjectSpec>,
}

/// One leg of the demonstrator's plan: where the tool centre point goes, how fast a person
/// would move there, and what the gripper does.
#[derive(Clone, Debug, PartialEq)]
pub struct Leg {
    pub to_m: [f64; 3],
    pub yaw_rad: f64,
    /// 0: the hand points down; π/2: it points horizontally along its yaw (a side grasp).
    pub pitch_rad: f64,
    /// Gripper width commanded during the leg (0 closes on whatever is between the fingers).
    pub gripper_m: f64,
    /// Mean speed a person moves at here (m/s).
    pub speed_m_s: f64,
    /// Shortest duration (e.g. waiting for the fingers to close).
    pub min_duration_s: f64,
    /// Whether this part genuinely needs precision (ground truth).
    pub precise: bool,
    pub subtask: &'static str,
    /// Whether a person might hesitate before this leg (only ever before free legs).
    pub may_hesitate: bool,
    /// The held object the person watches here: they line it up with the target instead of
    /// the hand (e.g. the plug over the socket).
    pub guide: Option<&'static str>,
}

/// Seeded placement of a task's objects.
pub fn layout(task: TaskKind, seed: u64) -> Layout {
    let mut rng = fastrand::Rng::with_seed(seed ^ 0x766f_6c74_7369_6d00);
    let mut uniform = |lo: f64, hi: f64| lo + (hi - lo) * rng.f64();
    let objects = match task {
        TaskKind::PickAndPlace => pick_and_place::objects(&mut uniform),
        TaskKind::PushCup => push_cup::objects(&mut uniform),
        TaskKind::TowerTransfer => tower_transfer::objects(&mut uniform),
        TaskKind::PlugInsertion => plug_insertion::objects(&mut uniform),
        TaskKind::TableSorting => table_sorting::objects(&mut uniform),
    };
    Layout { task, seed, objects }
}

impl Layout {
    fn spec(&self, name: &str) -> &ObjectSpec {
        self.objects.iter().find(|o| o.name == name).unwrap_or_else(|| panic!("layout has no `{name}`"))
    }

    fn at(&self, name: &str) -> [f64; 3] {
        self.spec(name).position_m
    }
}

/// The demonstrator's plan for a layout.
pub fn plan(layout: &Layout) -> Vec<Leg> {
    let mut legs = Vec::new();
    match layout.task {
        TaskKind::PickAndPlace => pick_and_place::plan(layout, &mut legs),
        TaskKind::PushCup => push_cup::plan(layout, &mut legs),
        TaskKind::TowerTransfer => tower_transfer::plan(layout, &mut legs),
        TaskKind::PlugInsertion => plug_insertion::plan(layout, &mut legs),
        TaskKind::TableSorting => table_sorting::plan(layout, &mut legs),
    }
    legs
}

/// What a task's judge says: (detail, the failure's cause if any, how far what should have
/// stayed put moved in m).
type Judgement = (String, Option<String>, f64);

/// The horizontal distance between two points (m).
fn horizontal(a: Vector3<f64>, b: Vector3<f64>) -> f64 {
    ((a.x - b.x).powi(2) + (a.y - b.y).powi(2)).sqrt()
}

/// Whether the hand has let go of `name`.
fn released(scene: &Scene, name: &str) -> bool {
    !scene.hand_touches(name)
}

/// The result of a task.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Outcome {
    pub success: bool,
    /// What was checked, or what went wrong.
    pub detail: String,
    /// Why the task failed, in a few words that repeat across rollouts (for counting); none
    /// on success.
    pub failure: Option<String>,
    /// How far the objects that should have stayed put moved (largest, m).
    pub disturbance_m: f64,
}

/// The first of `checks` that failed (a check is failed when its flag is set).
fn first_failure(checks: &[(bool, &str)]) -> Option<String> {
    checks.iter().find(|(failed, _)| *failed).map(|(_, what)| what.to_string())
}

/// Watches a task while it runs (things that can go wrong on the way) and judges the end.
#[derive(Clone, Debug)]
pub struct TaskMonitor {
    layout: Layout,
    /// The cup's last two positions while carried (for its 50 ms mean acceleration).
    cup_track: Vec<Vector3<f64>>,
    peak_cup_acceleration_m_s2: f64,
    spilled: bool,
}

impl TaskMonitor {
    pub fn new(layout: &Layout) -> Self {
        TaskMonitor { layout: layout.clone(), cup_track: Vec::new(), peak_cup_acceleration_m_s2: 0.0, spilled: false }
    }

    /// Called once per high-level period (`period_s`): what can go wrong on the way.
    pub fn observe(&mut self, scene: &Scene, period_s: f64) {
        if self.layout.task == TaskKind::PickAndPlace {
            pick_and_place::observe(self, scene, period_s);
        }
    }

    fn moved(&self, scene: &Scene, name: &str) -> f64 {
        let start = Vector3::from(self.layout.at(name));
        let now = scene.position_of(name);
        ((now.x - start.x).powi(2) + (now.y - start.y).powi(2)).sqrt()
    }

    /// Whether the task is done, judged on the scene as it is now.
    pub fn outcome(&self, scene: &Scene) -> Outcome {
        // A task succeeds when none of its checks failed.
        let (detail, failure, disturbance_m) = match self.layout.task {
            TaskKind::PickAndPlace => pick_and_place::judge(self, scene),
            TaskKind::PushCup => push_cup::judge(self, scene),
            TaskKind::TowerTransfer => tower_transfer::judge(self, scene),
            TaskKind::PlugInsertion => plug_insertion::judge(self, scene),
            TaskKind::TableSorting => table_sorting::judge(self, scene),
        };
        Outcome { success: failure.is_none(), detail, failure, disturbance_m }
    }
}
