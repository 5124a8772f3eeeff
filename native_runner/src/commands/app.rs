//! `volt app`: the label editor in a desktop window (eframe). Over a dataset it answers the
//! editor's requests from files, through the same [`Catalog`] as `volt serve`, on worker
//! threads; over label files alone it shows their lanes from memory.

use clap::Args;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{channel, Receiver, Sender};
use std::sync::{Arc, Mutex};

use volt_app::api::{DataSource, Failure, Reply, Request};
use volt_app::memory_source::MemorySource;
use volt_app::VoltApp;

use super::dataset::RecordingArgs;
use super::serve::LaneArgs;
use crate::error::CliError;
use volt_datasets::labels_input::{label_paths, read_label_file};
use volt_datasets::Dataset;
use volt_serve::catalog::{labellings_arg, Catalog};

#[derive(Args, Debug)]
pub struct AppArgs {
    /// A dataset (MCAP, LeRobot, robomimic, ALOHA) to label, or label files and labels
    /// directories to look at without one (each labelling a lane of its episode). None: the
    /// bundled example labelling.
    pub paths: Vec<PathBuf>,
    /// With a dataset: its lanes (`--labels`) and where human labels go (`--human`).
    #[command(flatten)]
    pub lanes: LaneArgs,
    #[command(flatten)]
    pub recording: RecordingArgs,
}

/// Worker threads answering the editor's requests.
const WORKERS: usize = 2;

type Answer = (Request, Result<Reply, Failure>);

/// The editor's data source over a catalog: requests go to worker threads, replies come back
/// on a channel and wake the window.
pub struct FileSource {
    requests: Sender<Request>,
    replies: Receiver<Answer>,
}

impl FileSource {
    pub fn new(catalog: Arc<Catalog>, ctx: eframe::egui::Context) -> Self {
        let (requests, inbox) = channel::<Request>();
        let (outbox, replies) = channel::<Answer>();
        let inbox = Arc::new(Mutex::new(inbox));
        for _ in 0..WORKERS {
            let (inbox, outbox, catalog, ctx) = (inbox.clone(), outbox.clone(), catalog.clone(), ctx.clone());
            std::thread::spawn(move || loop {
                let next = inbox.lock().expect("request queue").recv();
                let Ok(request) = next else { return };
                let reply = catalog.answer(&request);
                if outbox.send((request, reply)).is_err() {
                    return;
                }
                ctx.request_repaint();
            });
        }
        FileSource { requests, replies }
    }
}

impl DataSource for FileSource {
    fn send(&mut self, request: Request) {
        let _ = self.requests.send(request);
    }

    fn poll(&mut self) -> Vec<Answer> {
        self.replies.try_iter().collect()
    }
}

/// Whether `path` holds labels rather than a dataset.
fn is_labels(path: &Path) -> bool {
    let name = path.to_string_lossy();
    if path.is_file() {
        return name.ends_with(".json");
    }
    path.is_dir()
        && std::fs::read_dir(path).is_ok_and(|entries| {
            let names: Vec<String> = entries.flatten().map(|e| e.file_name().to_string_lossy().to_string()).collect();
            !names.is_empty() && names.iter().all(|n| n.ends_with(".labels.json") || n == "history")
        })
}

/// Opens the window on the dataset or label files `args` name.
pub fn run(args: &AppArgs) -> Result<(), CliError> {
    let source: Box<dyn FnOnce(eframe::egui::Context) -> Box<dyn DataSource> + Send> = match args.paths.as_slice() {
        [path] if !is_labels(path) => {
            let dataset = Dataset::open(path, &args.recording.read_options()?)?;
            let catalog =
                Arc::new(Catalog::new(dataset, path, labellings_arg(&args.lanes.labels)?, args.lanes.human.clone())?);
            Box::new(move |ctx| Box::new(FileSource::new(catalog, ctx)))
        }
        paths => {
            if !args.lanes.labels.is_empty() {
                return Err(CliError::usage("--labels needs a dataset to go with (volt app DATASET --labels DIR)"));
            }
            let labellings = read_labellings(paths)?;
            Box::new(move |_| Box::new(MemorySource::from_labellings(labellings)))
        }
    };
    let options = eframe::NativeOptions {
        viewport: eframe::egui::ViewportBuilder::default().with_inner_size([1400.0, 900.0]),
        ..Default::default()
    };
    eframe::run_native(
        "VOLT label editor",
        options,
        Box::new(move |cc| Ok(Box::new(VoltApp::with_source(source(cc.egui_ctx.clone()))))),
    )
    .map_err(|e| {
        CliError::usage(format!(
            "cannot open a window: {e} (a desktop session is needed; in a browser, use `volt serve`)"
        ))
    })
}

/// The label files under `paths` (the bundled example when there are none).
fn read_labellings(paths: &[PathBuf]) -> Result<Vec<volt_core::labels::schema::Labels>, CliError> {
    let mut labellings = Vec::new();
    for path in paths {
        for file in label_paths(path)? {
            let read = read_label_file(&file)?;
            for warning in &read.warnings {
                eprintln!("warning: {}: {} (shown repaired)", file.display(), warning.message);
            }
            labellings.push(read.labels);
        }
    }
    if labellings.is_empty() {
        labellings.push(volt_app::bundled_example());
    }
    Ok(labellings)
}
