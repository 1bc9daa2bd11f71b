//! DDS plumbing on `ros2-client` (RustDDS): one node, topics by ROS name, QoS as PX4's bridge
//! uses them, and subscriptions read by blocking threads into one channel.

use ros2_client::{
    Context, ContextOptions, Message, MessageTypeName, Name, Node, NodeName, NodeOptions,
    QosProfile,
};
use serde::de::DeserializeOwned;
use std::sync::mpsc::Sender;
use std::time::Instant;

pub use ros2_client::qos::{Durability, History, WhenFull};
/// The publisher and subscription types of the DDS stack.
pub use ros2_client::{Publisher, Subscription};

/// Errors setting up DDS.
#[derive(Debug, thiserror::Error)]
#[error("DDS: {0}")]
pub struct DdsError(pub String);

fn err(e: impl std::fmt::Debug) -> DdsError {
    DdsError(format!("{e:?}"))
}

/// Best effort, volatile, keep-last 1: PX4's `/fmu/out` topics and sensor streams. A best-effort
/// reader also matches a reliable writer (`vrpn_mocap`'s).
pub fn qos_best_effort() -> QosProfile {
    QosProfile::subscription_default()
        .reliability_best_effort()
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 1 })
}

/// Reliable, volatile, keep-last `depth`: writers to `/fmu/in` (as `px4_ros_com`'s examples; a
/// reliable writer matches best-effort and reliable readers alike) and the mission events.
pub fn qos_reliable(depth: usize) -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::Wait(std::time::Duration::from_millis(1)))
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth })
}

/// `pkg/msg/Type` split for ros2-client.
fn type_name(ros_type: &str) -> MessageTypeName {
    let mut it = ros_type.split("/msg/");
    let pkg = it.next().unwrap_or_default();
    let name = it.next().unwrap_or_default();
    MessageTypeName::new(pkg, name)
}

/// A ROS topic name as namespace and base name.
pub fn ros_name(topic: &str) -> Result<Name, DdsError> {
    let t = topic.trim_end_matches('/');
    let (ns, base) = match t.rfind('/') {
        Some(0) => ("/", &t[1..]),
        Some(i) => (&t[..i], &t[i + 1..]),
        None => ("/", t),
    };
    Name::new(ns, base)
        .map_err(|e| DdsError(format!("`{topic}` is not a valid ROS topic name: {e:?}")))
}

/// One participant and node.
pub struct Dds {
    /// The node.
    pub node: Node,
    /// Its context (keep it alive as long as the node).
    pub context: Context,
}

impl Dds {
    /// Join DDS domain `domain_id` as node `name`.
    pub fn new(domain_id: u16, name: &str) -> Result<Self, DdsError> {
        let context =
            Context::with_options(ContextOptions::new().domain_id(domain_id)).map_err(err)?;
        let node = context
            .new_node(
                NodeName::new("/aeroscrew", name).map_err(err)?,
                NodeOptions::new(),
            )
            .map_err(err)?;
        Ok(Self { node, context })
    }

    /// A publisher on ROS topic `topic` of ROS type `ros_type` (e.g. `px4_msgs/msg/ActuatorMotors`).
    pub fn publisher<M: Message>(
        &mut self,
        topic: &str,
        ros_type: &str,
        qos: QosProfile,
    ) -> Result<Publisher<M>, DdsError> {
        let t = self
            .node
            .create_topic(&ros_name(topic)?, type_name(ros_type), &qos)
            .map_err(err)?;
        self.node.create_publisher(&t, Some(qos)).map_err(err)
    }

    /// A subscription.
    pub fn subscription<M: Message + 'static>(
        &mut self,
        topic: &str,
        ros_type: &str,
        qos: QosProfile,
    ) -> Result<Subscription<M>, DdsError> {
        let t = self
            .node
            .create_topic(&ros_name(topic)?, type_name(ros_type), &qos)
            .map_err(err)?;
        self.node.create_subscription(&t, Some(qos)).map_err(err)
    }
}

/// Read `sub` on a thread of its own, forwarding every sample (with its arrival instant) or
/// decoding error through `tx` as `wrap` makes it. The thread ends when the receiver is gone.
pub fn spawn_reader<M, E>(
    name: &str,
    sub: Subscription<M>,
    tx: Sender<E>,
    wrap: fn(Result<M, String>, Instant) -> E,
) where
    M: Message + DeserializeOwned + Send + 'static,
    E: Send + 'static,
{
    let _ = std::thread::Builder::new()
        .name(name.to_string())
        .spawn(move || {
            use futures::StreamExt;
            futures::executor::block_on(async {
                let stream = sub.async_stream();
                futures::pin_mut!(stream);
                while let Some(r) = stream.next().await {
                    let e = wrap(
                        r.map(|(m, _)| m).map_err(|e| format!("{e:?}")),
                        Instant::now(),
                    );
                    if tx.send(e).is_err() {
                        return;
                    }
                }
            });
        });
}
