//! What every node shares: starting a ros2-client node in `/gsg`, topics, conversions.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::task::{Context as TaskContext, Poll, Wake, Waker};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::{Context as _, Result, anyhow, bail};
use gsg_core::{Game, Grid};
use gsg_msgs::ros2_client::{
    Context, ContextOptions, Node, NodeName, NodeOptions, ParameterValue, Publisher, QosProfile, Subscription,
};
use gsg_msgs::{Header, RosMessage, Time, qos, topics};

/// A node's ROS parameters, in declaration order.
pub type Params = Vec<(String, ParameterValue)>;

/// The parameters every node loading a scenario declares: `scenario` (as given), `grid`, `beta`,
/// `kappa`.
pub fn scenario_params(scenario: &str, game: &Game) -> Params {
    let p = &game.scenario().patrol;
    vec![
        ("scenario".into(), ParameterValue::String(scenario.to_string())),
        ("grid".into(), ParameterValue::Integer(game.n() as i64)),
        ("beta".into(), ParameterValue::Double(p.beta)),
        ("kappa".into(), ParameterValue::Double(p.kappa)),
    ]
}

/// The DDS domain: `ROS_DOMAIN_ID`, default 0.
pub fn domain_id() -> Result<u16> {
    match std::env::var("ROS_DOMAIN_ID") {
        Ok(v) if v.trim().is_empty() => Ok(0),
        Ok(v) => v.trim().parse().with_context(|| format!("ROS_DOMAIN_ID={v:?} is not a domain id (0..232)")),
        Err(_) => Ok(0),
    }
}

/// The environment variable that sets how many times a node sends each fresh sample's datagram to
/// a best-effort reader (gsg's per-step readers: sensors, actions, team state): 1 to
/// [`MAX_DDS_COPIES`], or `auto` ([`crate::auto_copies`]; the default); `gsg launch --copies
/// N|auto` sets it for every node (docs/ros2.md, "Loss and partitions").
pub const DDS_COPIES_VAR: &str = "GSG_DDS_COPIES";
pub const MAX_DDS_COPIES: u8 = 8;

/// Whether this node's DDS participant joins the user-traffic multicast group (`on`, the
/// default, the RTPS behaviour) or not (`off`: its readers are sent to by unicast only, and it
/// receives no multicast user traffic; the vendored RustDDS's `set_user_traffic_multicast`,
/// docs/ros2.md "Multicast").
pub const DDS_USER_MULTICAST_VAR: &str = "GSG_DDS_USER_MULTICAST";

/// [`DDS_USER_MULTICAST_VAR`]'s value: unset or empty is `on`.
pub fn dds_user_multicast(v: Option<&str>) -> Result<bool> {
    match v.map(str::trim) {
        None | Some("") | Some("on") => Ok(true),
        Some("off") => Ok(false),
        Some(other) => bail!("{DDS_USER_MULTICAST_VAR}={other}: expected on or off"),
    }
}

/// How many copies of each fresh per-step sample a node sends.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Copies {
    /// Always this many (1..=[`MAX_DDS_COPIES`]).
    Fixed(u8),
    /// From the losses the node sees ([`crate::auto_copies::AutoCopies`]), starting at one.
    Auto,
}

impl std::fmt::Display for Copies {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Copies::Fixed(n) => write!(f, "{n}"),
            Copies::Auto => write!(f, "auto"),
        }
    }
}

impl std::str::FromStr for Copies {
    type Err = String;
    fn from_str(v: &str) -> std::result::Result<Self, String> {
        match v.trim() {
            "auto" => Ok(Copies::Auto),
            t => match t.parse::<u8>() {
                Ok(n) if (1..=MAX_DDS_COPIES).contains(&n) => Ok(Copies::Fixed(n)),
                _ => Err(format!("{v:?} is not a number of copies (1..={MAX_DDS_COPIES}) or auto")),
            },
        }
    }
}

/// [`DDS_COPIES_VAR`]'s value: unset or empty is `auto` (the default); anything but
/// 1..=[`MAX_DDS_COPIES`] or `auto` is an error naming the variable.
pub fn dds_copies(value: Option<&str>) -> Result<Copies> {
    match value.map(str::trim) {
        None | Some("") => Ok(Copies::Auto),
        Some(v) => v.parse().map_err(|e: String| anyhow!("{DDS_COPIES_VAR}={e}")),
    }
}

/// The adaptive copy count of this node when [`DDS_COPIES_VAR`] is `auto` (a node that sends
/// per-step samples keeps one and reports each step to it).
pub fn auto_copies_from_env() -> Option<crate::auto_copies::AutoCopies> {
    matches!(dds_copies(std::env::var(DDS_COPIES_VAR).ok().as_deref()), Ok(Copies::Auto))
        .then(|| crate::auto_copies::AutoCopies::new(crate::auto_copies::AUTO_MAX))
}

/// Counts a received sample in `gaps` by its writer and sequence number (`--copies auto`'s loss
/// evidence).
pub fn sample_seen(gaps: &mut crate::auto_copies::SeqGaps, info: &ros2_client::MessageInfo) {
    gaps.seen(writer_key(info), info.sequence_number());
}

/// The writer of a received sample, as [`crate::auto_copies::SeqGaps`] keys it (the GID's first
/// 16 bytes: the writer's GUID).
fn writer_key(info: &ros2_client::MessageInfo) -> [u8; 16] {
    let mut k = [0u8; 16];
    let g = info.publisher_gid();
    let b = g.as_bytes();
    let n = b.len().min(16);
    k[..n].copy_from_slice(&b[..n]);
    k
}

/// Reports one ended step to `auto` (if any), with a sequence `gap` and a `resend` or not
/// ([`crate::auto_copies::AutoCopies::step`]): applies and logs a change of the copy count.
pub fn auto_copies_step(auto: &mut Option<crate::auto_copies::AutoCopies>, gap: bool, resend: bool) {
    if let Some(c) = auto.as_mut().and_then(|a| a.step(gap, resend)) {
        rustdds::set_best_effort_copies(c);
        log(&format!("copies auto: now {c} per fresh per-step sample"));
    }
}

/// The DDS context (one participant) of node `/gsg/<node>`, on the domain of `ROS_DOMAIN_ID`,
/// secured by DDS Security when ROS 2's variables ask for it (`ROS_SECURITY_ENABLE=true`: the
/// node's enclave in `ROS_SECURITY_KEYSTORE`, [`crate::security::enclave_from_env`]). RustDDS gives
/// its discovery thread 10 s to start; on a starved machine (a cold debug build, many nodes
/// starting at once on two cores) that can fail once, so this tries three times before giving
/// up rather than leave the graph without the node.
pub fn new_context(node: &str) -> Result<Context> {
    let domain = domain_id()?;
    match dds_copies(std::env::var(DDS_COPIES_VAR).ok().as_deref())? {
        Copies::Fixed(n) => {
            rustdds::set_best_effort_copies(n);
            if n > 1 {
                log(&format!("sending each fresh sample {n} times to best-effort readers ({DDS_COPIES_VAR})"));
            }
        }
        Copies::Auto => rustdds::set_best_effort_copies(1),
    }
    rustdds::set_user_traffic_multicast(dds_user_multicast(std::env::var(DDS_USER_MULTICAST_VAR).ok().as_deref())?);
    let enclave = crate::security::enclave_from_env(node, |k| std::env::var(k).ok(), |p| p.is_file())?;
    match &enclave {
        Some(dir) => log(&format!("DDS Security on: enclave {}", dir.display())),
        None if crate::security::security_enabled(std::env::var("ROS_SECURITY_ENABLE").ok().as_deref()) => log(
            "ROS_SECURITY_ENABLE=true but the enclave is incomplete and the strategy is not Enforce: running unsecured",
        ),
        None => {}
    }
    let mut tries = 0;
    loop {
        tries += 1;
        let mut options = ContextOptions::new().domain_id(domain);
        if let Some(dir) = &enclave {
            // gsg's keystore writes unencrypted PKCS#8 keys (RustDDS reads no encrypted one).
            options = options.enable_security(dir, String::new());
        }
        match Context::with_options(options) {
            Ok(c) => return Ok(c),
            Err(e) if tries < 3 => log(&format!("creating the DDS context (domain {domain}) failed, retrying: {e}")),
            Err(e) => return Err(anyhow!("creating the DDS context (domain {domain}), {tries} tries: {e}")),
        }
    }
}

/// Readers of `publisher`'s topic this node knows of: matched per ros2-client's match events, or,
/// should those have been missed, in RustDDS's discovery database (remote participants only).
pub fn readers_seen<M: RosMessage>(node: &Node, publisher: &Publisher<M>, relative: &str) -> usize {
    publisher.get_subscription_count(node).max(node.subscription_count(&format!("{}/{relative}", topics::NAMESPACE)))
}

/// Writers of `subscription`'s topic this node knows of (as [`readers_seen`]).
pub fn writers_seen<M: RosMessage>(node: &Node, subscription: &Subscription<M>, relative: &str) -> usize {
    subscription.get_publisher_count(node).max(node.publisher_count(&format!("{}/{relative}", topics::NAMESPACE)))
}

/// A running node: the ros2-client node and the thread spinning it (graph discovery,
/// parameter services, `/rosout`). Stops the spinner when dropped.
pub struct RosNode {
    pub node: Node,
    spin: Option<JoinHandle<()>>,
    /// Republishes the participant's `ros_discovery_info` ([`REPUBLISH_AT`]) until dropped.
    republish: Option<(Arc<AtomicBool>, JoinHandle<()>)>,
}

/// When (after start) a node publishes its `ros_discovery_info` again, then every 10 s: a ROS 2
/// peer that missed the first one (rclpy on Fast DDS sometimes did: `rclpy_graph.sh`) still
/// lists the node. Harmless to every peer: the sample is the same.
pub const REPUBLISH_AT: [Duration; 4] =
    [Duration::from_secs(1), Duration::from_secs(3), Duration::from_secs(6), Duration::from_secs(10)];

fn republish_thread(context: gsg_msgs::ros2_client::Context, done: Arc<AtomicBool>) -> JoinHandle<()> {
    std::thread::spawn(move || {
        let start = Instant::now();
        let mut k = 0usize;
        while !done.load(Ordering::Relaxed) {
            let due = REPUBLISH_AT
                .get(k)
                .copied()
                .unwrap_or_else(|| REPUBLISH_AT[REPUBLISH_AT.len() - 1] * (k + 2 - REPUBLISH_AT.len()) as u32);
            if start.elapsed() >= due {
                context.republish_node_infos();
                k += 1;
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    })
}

impl RosNode {
    /// Starts node `/gsg/<name>` on the domain of `ROS_DOMAIN_ID`, with no parameters.
    pub fn start(name: &str) -> Result<RosNode> {
        RosNode::start_with(name, Vec::new())
    }

    /// Starts node `/gsg/<name>` with read-only ROS parameters (`ros2 param list/get` see them
    /// through ros2-client's parameter services; a `set` is refused: the settings are fixed at
    /// start).
    pub fn start_with(name: &str, params: Params) -> Result<RosNode> {
        let context = new_context(name)?;
        let node_name = NodeName::new(topics::NAMESPACE, name).map_err(|e| anyhow!("node name {name:?}: {e}"))?;
        // The validator also sees the declarations at creation: accept those, refuse later sets.
        let created = Arc::new(AtomicBool::new(false));
        let frozen = Arc::clone(&created);
        let mut options = NodeOptions::new().parameter_validator(Box::new(move |name: &str, _: &ParameterValue| {
            if frozen.load(Ordering::Relaxed) {
                Err(format!("parameter {name} is read-only: restart the node with other options"))
            } else {
                Ok(())
            }
        }));
        for (k, v) in params {
            options = options.declare_parameter(&k, v);
        }
        let mut node = context.new_node(node_name, options).map_err(|e| anyhow!("creating node {name}: {e}"))?;
        created.store(true, Ordering::Relaxed);
        let spinner = node.spinner().map_err(|e| anyhow!("node spinner: {e}"))?;
        let spin = std::thread::spawn(move || {
            let _ = futures::executor::block_on(spinner.spin());
        });
        let done = Arc::new(AtomicBool::new(false));
        let republish = Some((Arc::clone(&done), republish_thread(context, done)));
        Ok(RosNode { node, spin: Some(spin), republish })
    }

    /// `/gsg/<relative>` with the reliable QoS, and that QoS for `M`'s endpoints.
    fn topic<M: RosMessage>(
        &mut self,
        relative: &str,
    ) -> Result<(gsg_msgs::ros2_client::dds::rustdds::Topic, QosProfile)> {
        let qos = qos::reliable();
        let topic = self
            .node
            .create_topic(&topics::name(relative), M::message_type_name(), &qos)
            .map_err(|e| anyhow!("topic /gsg/{relative}: {e}"))?;
        Ok((topic, qos::typed::<M>(qos)?))
    }

    pub fn publisher<M: RosMessage>(&mut self, relative: &str) -> Result<Publisher<M>> {
        let (topic, qos) = self.topic::<M>(relative)?;
        self.node.create_publisher::<M>(&topic, Some(qos)).map_err(|e| anyhow!("publisher /gsg/{relative}: {e}"))
    }

    pub fn subscription<M: RosMessage>(&mut self, relative: &str) -> Result<Subscription<M>> {
        let (topic, qos) = self.topic::<M>(relative)?;
        self.node.create_subscription::<M>(&topic, Some(qos)).map_err(|e| anyhow!("subscription /gsg/{relative}: {e}"))
    }

    /// A subscription of a per-step topic ([`qos::lockstep_reader`]: best effort).
    pub fn lockstep_subscription<M: RosMessage>(&mut self, relative: &str) -> Result<Subscription<M>> {
        let (topic, _) = self.topic::<M>(relative)?;
        let qos = qos::typed::<M>(qos::lockstep_reader())?;
        self.node.create_subscription::<M>(&topic, Some(qos)).map_err(|e| anyhow!("subscription /gsg/{relative}: {e}"))
    }
}

impl Drop for RosNode {
    fn drop(&mut self) {
        if let Some((done, h)) = self.republish.take() {
            done.store(true, Ordering::Relaxed);
            let _ = h.join();
        }
        self.node.stop_spinner();
        if let Some(h) = self.spin.take() {
            let _ = h.join();
        }
    }
}

/// Takes every sample waiting on `sub`; read errors (undecodable samples) are logged and
/// counted in `errors`, never fatal.
pub fn drain<M>(sub: &Subscription<M>, what: &str, errors: &mut u32) -> Vec<M>
where
    M: RosMessage + serde::de::DeserializeOwned,
{
    let mut out = Vec::new();
    for _ in 0..1000 {
        match sub.take() {
            Ok(Some((m, _))) => out.push(m),
            Ok(None) => break,
            Err(e) => {
                *errors += 1;
                log(&format!("undecodable sample on {what}: {e:?}"));
                break;
            }
        }
    }
    out
}

/// One log line on stderr, prefixed with the process's node name.
pub fn log(msg: &str) {
    let who = NODE_LABEL.get().map(String::as_str).unwrap_or("gsg");
    say(&format!("[{who}] {msg}"));
}

/// One line on stderr in a single write: the launcher and its nodes share one stderr, and a
/// line written piecewise (as `eprintln!` does) can be cut by another process's line.
pub fn say(line: &str) {
    use std::io::Write as _;
    let mut buf = String::with_capacity(line.len() + 1);
    buf.push_str(line);
    buf.push('\n');
    let _ = std::io::stderr().lock().write_all(buf.as_bytes());
}

static NODE_LABEL: std::sync::OnceLock<String> = std::sync::OnceLock::new();

/// The node name [`log`] prefixes its lines with ("gsg" before [`set_label`]).
pub fn label() -> &'static str {
    NODE_LABEL.get().map(String::as_str).unwrap_or("gsg")
}

pub fn set_label(name: &str) {
    let _ = NODE_LABEL.set(name.to_string());
}

/// Sim time of step `t` of `episode`: one second per step, episodes `horizon + 1` s apart.
pub fn sim_time(game: &Game, episode: u64, t: usize) -> Time {
    let per_episode = game.horizon() as i64 + 1;
    let secs = (episode as i64).saturating_mul(per_episode).saturating_add(t as i64);
    Time::from_nanos(secs.saturating_mul(1_000_000_000))
}

pub fn header(stamp: Time) -> Header {
    Header { stamp, frame_id: "park".into() }
}

pub fn to_msg_cell(grid: Grid, index: usize) -> gsg_msgs::Cell {
    let c = grid.cell(index);
    gsg_msgs::Cell { row: c.row as u16, col: c.col as u16 }
}

/// A wire cell as a row-major index, if it is inside the grid.
pub fn from_msg_cell(grid: Grid, c: &gsg_msgs::Cell) -> Option<usize> {
    let n = grid.size();
    let (r, col) = (c.row as usize, c.col as usize);
    (r < n && col < n).then(|| r * n + col)
}

/// Set by SIGINT/SIGTERM handlers of the caller (the CLI); nodes poll it to end cleanly.
pub static STOP: AtomicBool = AtomicBool::new(false);

pub fn stopping() -> bool {
    STOP.load(Ordering::Relaxed)
}

/// Wakes a thread parked in [`wait_until`] (a sample arrived: RustDDS calls the reader's waker).
struct Unpark(std::thread::Thread);

impl Wake for Unpark {
    fn wake(self: Arc<Self>) {
        self.0.unpark();
    }
    fn wake_by_ref(self: &Arc<Self>) {
        self.0.unpark();
    }
}

/// The longest a wait sleeps before it looks at [`stopping`] again (Ctrl-C stays prompt).
const STOP_CHECK: Duration = Duration::from_millis(50);

/// Drives `fut` on this thread until it is ready or `deadline` passes (`None`), sleeping in
/// between: the thread wakes when a sample arrives, not on a polling timer. This is what keeps
/// the lockstep fast on few cores: ten processes that nap-and-poll spend the CPU the step needs.
/// A deadline in the past polls once. Returns `None` as well when the process is stopping.
pub fn wait_until<F: std::future::Future + Unpin>(fut: &mut F, deadline: Instant) -> Option<F::Output> {
    let waker = Waker::from(Arc::new(Unpark(std::thread::current())));
    let mut cx = TaskContext::from_waker(&waker);
    loop {
        if let Poll::Ready(out) = std::pin::Pin::new(&mut *fut).poll(&mut cx) {
            return Some(out);
        }
        let now = Instant::now();
        if now >= deadline || stopping() {
            return None;
        }
        // A spurious or stale unpark only costs one more poll.
        std::thread::park_timeout((deadline - now).min(STOP_CHECK));
    }
}

/// The next item of `stream` before `deadline` (see [`wait_until`]); `None` at the deadline.
pub fn next_before<S: futures::Stream + Unpin>(stream: &mut S, deadline: Instant) -> Option<S::Item> {
    use futures::StreamExt as _;
    wait_until(&mut stream.next(), deadline).flatten()
}

/// Several sample streams read as one (see [`merge`]).
pub struct Merged<'a, T> {
    streams: Vec<Option<futures::stream::LocalBoxStream<'a, T>>>,
    next: usize,
}

/// Merges sample streams so that every poll polls each of them, from a rotating start (no
/// reader starves). Unlike `futures::stream::select_all`, which re-polls only the streams whose
/// waker fired, a re-poll after a [`wait_until`] timeout looks at every reader again: a wake-up
/// lost between RustDDS and this process costs one stop-check period, not the rest of the step.
pub fn merge<'a, T>(streams: Vec<futures::stream::LocalBoxStream<'a, T>>) -> Merged<'a, T> {
    Merged { streams: streams.into_iter().map(Some).collect(), next: 0 }
}

impl<T> futures::Stream for Merged<'_, T> {
    type Item = T;

    fn poll_next(mut self: std::pin::Pin<&mut Self>, cx: &mut TaskContext<'_>) -> Poll<Option<T>> {
        use futures::StreamExt as _;
        let n = self.streams.len();
        for i in 0..n {
            let k = (self.next + i) % n;
            let Some(stream) = self.streams[k].as_mut() else { continue };
            match stream.poll_next_unpin(cx) {
                Poll::Ready(Some(item)) => {
                    self.next = (k + 1) % n;
                    return Poll::Ready(Some(item));
                }
                Poll::Ready(None) => self.streams[k] = None,
                Poll::Pending => {}
            }
        }
        if self.streams.iter().all(Option::is_none) { Poll::Ready(None) } else { Poll::Pending }
    }
}

/// A short sleep of a polling loop (startup and discovery waits only; the per-step paths wait
/// on samples with [`next_before`]).
pub fn nap() {
    std::thread::sleep(Duration::from_micros(300));
}

/// The game's shared pointer type, re-exported for the node configs.
pub type GameRef = Arc<Game>;

/// Messages this process published, per absolute topic name (for `gsg bench record`, which checks
/// that the recorder got every one).
static PUBLISHED: std::sync::Mutex<std::collections::BTreeMap<String, u64>> =
    std::sync::Mutex::new(std::collections::BTreeMap::new());

/// Counts one message published on `/gsg/<relative>` (or on `relative` if it starts with `/`).
pub fn count_published(relative: &str) {
    let topic =
        if relative.starts_with('/') { relative.to_string() } else { format!("{}/{relative}", topics::NAMESPACE) };
    if let Ok(mut m) = PUBLISHED.lock() {
        *m.entry(topic).or_insert(0) += 1;
    }
}

/// With `GSG_REPORT_PUBLISHED=1` in the environment, prints `published {"topic": count, ...}` on
/// stdout (at a node's exit); `gsg bench dds --record` and the recording tests set it.
pub fn print_published() {
    if std::env::var("GSG_REPORT_PUBLISHED").as_deref() != Ok("1") {
        return;
    }
    if let Ok(m) = PUBLISHED.lock()
        && !m.is_empty()
    {
        crate::protocol::emit(crate::protocol::PUBLISHED, &serde_json::to_string(&*m).unwrap_or_default());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use futures::StreamExt as _;

    #[test]
    fn user_multicast_is_on_or_off_and_anything_else_is_refused_by_name() {
        assert!(dds_user_multicast(None).unwrap());
        assert!(dds_user_multicast(Some("")).unwrap());
        assert!(dds_user_multicast(Some("on")).unwrap());
        assert!(!dds_user_multicast(Some(" off ")).unwrap());
        let e = dds_user_multicast(Some("maybe")).unwrap_err().to_string();
        assert!(e.contains(DDS_USER_MULTICAST_VAR) && e.contains("maybe"), "{e}");
    }

    /// A reader whose samples can appear without a wake-up (a lost notification).
    struct Silent(Arc<std::sync::Mutex<Vec<u32>>>);

    impl futures::Stream for Silent {
        type Item = u32;
        fn poll_next(self: std::pin::Pin<&mut Self>, _: &mut TaskContext<'_>) -> Poll<Option<u32>> {
            match self.0.lock().unwrap().pop() {
                Some(x) => Poll::Ready(Some(x)),
                None => Poll::Pending,
            }
        }
    }

    #[test]
    fn copies_come_from_the_variable_and_bad_values_name_it() {
        assert_eq!(dds_copies(None).unwrap(), Copies::Auto);
        assert_eq!(dds_copies(Some(" ")).unwrap(), Copies::Auto);
        assert_eq!(dds_copies(Some("1")).unwrap(), Copies::Fixed(1));
        assert_eq!(dds_copies(Some("3")).unwrap(), Copies::Fixed(3));
        assert_eq!(dds_copies(Some("8")).unwrap(), Copies::Fixed(MAX_DDS_COPIES));
        assert_eq!(dds_copies(Some(" auto")).unwrap(), Copies::Auto);
        for c in [Copies::Auto, Copies::Fixed(2)] {
            assert_eq!(c.to_string().parse::<Copies>().unwrap(), c);
        }
        for bad in ["0", "9", "two", "-1", "300", "Auto"] {
            let e = dds_copies(Some(bad)).unwrap_err().to_string();
            assert!(e.contains(DDS_COPIES_VAR) && e.contains(bad), "{e}");
        }
    }

    #[test]
    fn a_sample_that_arrives_without_a_wake_up_is_still_seen() {
        let queue = Arc::new(std::sync::Mutex::new(Vec::new()));
        let mut merged =
            merge(vec![Silent(Arc::clone(&queue)).boxed_local(), futures::stream::pending().boxed_local()]);
        assert_eq!(next_before(&mut merged, Instant::now()), None);
        let q = Arc::clone(&queue);
        let late = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(20));
            q.lock().unwrap().push(7);
        });
        assert_eq!(next_before(&mut merged, Instant::now() + Duration::from_secs(2)), Some(7));
        late.join().unwrap();
        // futures' select_all, by contrast, never polls the silent stream again.
        let queue = Arc::new(std::sync::Mutex::new(Vec::new()));
        let mut select = futures::stream::select_all(vec![Silent(Arc::clone(&queue)).boxed_local()]);
        assert_eq!(next_before(&mut select, Instant::now()), None);
        queue.lock().unwrap().push(7);
        assert_eq!(next_before(&mut select, Instant::now() + Duration::from_millis(150)), None);
    }

    #[test]
    fn merged_streams_take_turns_and_end_together() {
        let a = futures::stream::iter([1, 2, 3]).boxed_local();
        let b = futures::stream::iter([10, 20]).boxed_local();
        let got: Vec<i32> = futures::executor::block_on(merge(vec![a, b]).collect());
        assert_eq!(got, vec![1, 10, 2, 20, 3]);
    }

    #[test]
    fn a_wait_ends_at_its_deadline() {
        let mut never = merge::<u8>(vec![futures::stream::pending().boxed_local()]);
        let t = Instant::now();
        assert_eq!(next_before(&mut never, t + Duration::from_millis(80)), None);
        assert!(t.elapsed() >= Duration::from_millis(80));
    }
}
