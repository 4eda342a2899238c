//! Is the run a playback is about to publish onto live? A live run's nodes
//! publish the loop's topics themselves; a second publisher on a topic
//! feeds its readers two sources, and a lockstep node aborts its run on the
//! first tick out of order. A process under development, started first and
//! waiting for the playback, only subscribes (and publishes the topic it
//! computes, which the playback skips): that is the use `--run-id` is for.

use iceoryx2::prelude::MessagingPattern;
use iceoryx2::service::{ipc, Service};
use msgs::Topic;
use runtime::ipc::{IpcError, RunId};

use super::subscribers::{count_of, probe};
use super::PublishError;

/// The topics among `topics` that already have a publisher in `run`, and
/// how many nodes of the run are alive (dead ones cleaned first). Empty:
/// the run is not live where the playback would publish.
pub(super) fn live_publishers(
    run: &RunId,
    topics: &[Topic],
) -> Result<(Vec<Topic>, usize), PublishError> {
    let ipc_err = |source| PublishError::Ipc {
        run: run.clone(),
        source,
    };
    let census = run.clean_dead_nodes().map_err(ipc_err)?;
    if census.alive == 0 {
        return Ok((Vec::new(), 0));
    }
    let config = run.config().map_err(ipc_err)?;
    let node = probe(run).map_err(ipc_err)?;
    let mut busy = Vec::new();
    for &t in topics {
        let name = run.service_name(t.name()).map_err(ipc_err)?;
        let exists = ipc::Service::does_exist(&name, &config, MessagingPattern::PublishSubscribe)
            .map_err(|e| IpcError::Iceoryx {
                what: format!("looking for the service {name}"),
                detail: format!("{e:?}"),
            })
            .map_err(ipc_err)?;
        if exists && count_of(&node, run, t).map_err(ipc_err)?().publishers > 0 {
            busy.push(t);
        }
    }
    Ok((busy, census.alive))
}
