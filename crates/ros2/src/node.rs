//! A ROS 2 node with its background spinner (which tracks which remote readers and writers
//! matched ours), and the small waiting helpers both sides use.

use crate::Ros2Error;
use ros2_client::dds::rustdds::Topic;
use ros2_client::{
    Context, ContextOptions, MessageTypeName, Name, Node, NodeName, NodeOptions, QosProfile,
};
use std::future::Future;
use std::pin::pin;
use std::task::Context as TaskContext;
use std::time::{Duration, Instant};

/// How often the waiting loops look again.
pub(crate) const POLL: Duration = Duration::from_millis(1);

/// A node whose spinner runs on a thread of its own until the node is dropped.
pub(crate) fn spinning_node(domain_id: u16, name: &str) -> Result<Node, Ros2Error> {
    let context = Context::with_options(ContextOptions::new().domain_id(domain_id))
        .map_err(|e| Ros2Error::Dds(format!("cannot join DDS domain {domain_id}: {e:?}")))?;
    let node_name = NodeName::new("/", name)
        .map_err(|e| Ros2Error::Dds(format!("node name '{name}': {e:?}")))?;
    let mut node = context
        .new_node(node_name, NodeOptions::new())
        .map_err(|e| Ros2Error::Dds(format!("cannot create node '{name}': {e:?}")))?;
    let spinner = node
        .spinner()
        .map_err(|e| Ros2Error::Dds(format!("cannot start the node's spinner: {e:?}")))?;
    std::thread::Builder::new()
        .name(format!("ros2-spin-{name}"))
        .spawn(move || futures::executor::block_on(spinner.spin()))
        .map_err(|e| Ros2Error::Dds(format!("cannot start the spinner thread: {e}")))?;
    Ok(node)
}

/// A configured absolute name (validated with the config).
pub(crate) fn name(full: &str) -> Result<Name, Ros2Error> {
    Name::parse(full).map_err(|e| Ros2Error::Dds(format!("name '{full}': {e:?}")))
}

/// Reliable, volatile, the last few samples: the ROS 2 default for topics and services.
pub(crate) fn reliable(depth: usize) -> QosProfile {
    use ros2_client::qos::{Durability, History, WhenFull};
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth })
}

/// The action status topic's QoS on both sides: the latest status kept for late joiners.
pub(crate) fn status_qos() -> QosProfile {
    use ros2_client::qos::{Durability, History};
    reliable(1)
        .durability(Durability::TransientLocal)
        .history(History::KeepLast { depth: 1 })
}

/// A DDS error as a [`Ros2Error`], saying what was being set up.
pub(crate) fn dds<E: std::fmt::Debug>(what: &str) -> impl FnOnce(E) -> Ros2Error + '_ {
    move |e| Ros2Error::Dds(format!("{what}: {e:?}"))
}

/// The topic `full` of message type `ty`, reliable as ROS 2's default.
pub(crate) fn topic(node: &Node, full: &str, ty: MessageTypeName) -> Result<Topic, Ros2Error> {
    node.create_topic(&name(full)?, ty, &reliable(10))
        .map_err(dds(full))
}

/// Polls a fresh future from `start` every [`POLL`] until one is ready at once or `timeout`
/// has passed; `false` on timeout. The futures waited on here (matching of remote endpoints)
/// check the match state when made and then wait for the node's status events; an event can be
/// missed (the channel drops them when full), so a future is made anew each time rather than
/// kept, and no async runtime is needed.
pub(crate) fn wait_until<F: Future>(mut start: impl FnMut() -> F, timeout: Duration) -> bool {
    let deadline = Instant::now() + timeout;
    let waker = futures::task::noop_waker();
    let mut cx = TaskContext::from_waker(&waker);
    loop {
        let mut future = pin!(start());
        if future.as_mut().poll(&mut cx).is_ready() {
            return true;
        }
        if Instant::now() >= deadline {
            return false;
        }
        std::thread::sleep(POLL);
    }
}

/// Calls `attempt` until it gives a value or `timeout` has passed.
pub(crate) fn poll_for<T>(
    timeout: Duration,
    mut attempt: impl FnMut() -> Result<Option<T>, Ros2Error>,
) -> Result<Option<T>, Ros2Error> {
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(value) = attempt()? {
            return Ok(Some(value));
        }
        if Instant::now() >= deadline {
            return Ok(None);
        }
        std::thread::sleep(POLL);
    }
}

/// Seconds as a duration, for validated (finite, non-negative) config values.
pub(crate) fn secs(seconds: f64) -> Duration {
    Duration::try_from_secs_f64(seconds).unwrap_or(Duration::ZERO)
}
