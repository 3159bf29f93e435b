//! Start-up burst of DDS discovery (tests/peers/discovery_burst.sh): the RustDDS deadlock that
//! `third_party/patches/rustdds-0.15.1-discovery-notifications-unbounded.diff` fixes.
//!
//! `discovery_burst writers N SECS`: one participant with N writers on one topic, re-made every
//! second (so every other participant keeps discovering participants and writers) for SECS.
//! `discovery_burst churn SECS`: one participant that, for SECS, creates a reader on that topic
//! (one discovery notification per remote writer, sent while Discovery holds its database's read
//! lock) and at once more endpoints (each waits for the database's write lock). Exits 0 after SECS
//! with the number of endpoints made, 3 if one creation has not returned in 10 s (the deadlock).
use std::{
    sync::{
        Arc,
        atomic::{AtomicU64, Ordering},
    },
    thread,
    time::{Duration, Instant},
};

use gsg_msgs::msg::Cell;
use gsg_msgs::ros2_client::dds::rustdds::{self, DomainParticipant, QosPolicies, QosPolicyBuilder, TopicKind, policy};

const TOPIC: &str = "gsg_discovery_burst";

fn qos() -> QosPolicies {
    QosPolicyBuilder::new()
        .reliability(policy::Reliability::Reliable { max_blocking_time: rustdds::Duration::from_millis(100) })
        .durability(policy::Durability::Volatile)
        .history(policy::History::KeepLast { depth: 1 })
        .build()
}

fn usage() -> ! {
    eprintln!("usage: discovery_burst writers N SECS | churn SECS");
    std::process::exit(2)
}

fn number(arg: Option<String>) -> u64 {
    arg.and_then(|s| s.parse().ok()).unwrap_or_else(|| usage())
}

fn writers(n: u64, secs: u64) {
    let until = Instant::now() + Duration::from_secs(secs);
    while Instant::now() < until {
        let dp = DomainParticipant::new(0).expect("participant");
        let topic = dp
            .create_topic(TOPIC.into(), "gsg_msgs::msg::dds_::Cell_".into(), &qos(), TopicKind::NoKey)
            .expect("topic");
        let publisher = dp.create_publisher(&qos()).expect("publisher");
        let _writers: Vec<_> =
            (0..n).map(|_| publisher.create_datawriter_no_key_cdr::<Cell>(&topic, None).expect("writer")).collect();
        thread::sleep(Duration::from_secs(1));
    }
}

fn churn(secs: u64) {
    let made = Arc::new(AtomicU64::new(0));
    let watched = Arc::clone(&made);
    thread::spawn(move || {
        let (mut seen, mut since) = (0, Instant::now());
        loop {
            thread::sleep(Duration::from_millis(200));
            let now = watched.load(Ordering::Relaxed);
            if now != seen {
                (seen, since) = (now, Instant::now());
            } else if since.elapsed() > Duration::from_secs(10) {
                eprintln!("discovery_burst: stuck: an endpoint creation has not returned in 10 s ({now} made)");
                std::process::exit(3);
            }
        }
    });
    let dp = DomainParticipant::new(0).expect("participant");
    let topic =
        dp.create_topic(TOPIC.into(), "gsg_msgs::msg::dds_::Cell_".into(), &qos(), TopicKind::NoKey).expect("topic");
    let subscriber = dp.create_subscriber(&qos()).expect("subscriber");
    let publisher = dp.create_publisher(&qos()).expect("publisher");
    let until = Instant::now() + Duration::from_secs(secs);
    let mut i = 0u64;
    while Instant::now() < until {
        let _reader = subscriber.create_datareader_no_key_cdr::<Cell>(&topic, None).expect("reader");
        made.fetch_add(1, Ordering::Relaxed);
        let other = dp
            .create_topic(format!("{TOPIC}_{}", i % 16), "gsg_msgs::msg::dds_::Cell_".into(), &qos(), TopicKind::NoKey)
            .expect("topic");
        for _ in 0..4 {
            let _w = publisher.create_datawriter_no_key_cdr::<Cell>(&other, None).expect("writer");
            made.fetch_add(1, Ordering::Relaxed);
        }
        i += 1;
    }
    println!("discovery_burst: {} endpoints made in {secs} s", made.load(Ordering::Relaxed));
}

fn main() {
    let mut args = std::env::args().skip(1);
    match args.next().as_deref() {
        Some("writers") => {
            let n = number(args.next());
            writers(n, number(args.next()))
        }
        Some("churn") => churn(number(args.next())),
        _ => usage(),
    }
}
