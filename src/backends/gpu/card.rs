//! Which card a run is on. `--gpu N` (or `CLOTHBENCH_GPU=N`) names the N-th
//! CUDA device as CUDA numbers them, under `CUDA_VISIBLE_DEVICES` as
//! without it (a sweep's job is given one card that way, and is then card 0).
//! Vulkan does not honour `CUDA_VISIBLE_DEVICES` and orders adapters its own
//! way, so the wgpu adapter is chosen to be that card: the same device UUID
//! (`VkPhysicalDeviceIDProperties::deviceUUID` against `cuDeviceGetUuid`),
//! else the same PCI bus id. Without a CUDA driver there is nothing to match
//! and `--gpu N` is the N-th adapter in PCI bus order.

// CUDA's device list is read here, below both the CUDA techniques and the
// wgpu set-up (which matches its adapter to it): cudarc's probes are unsafe.
#![allow(unsafe_code)]

use std::sync::OnceLock;

/// One card as a driver describes it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Card {
    pub name: String,
    /// The device UUID, as CUDA and Vulkan both give it.
    pub uuid: Option<[u8; 16]>,
    /// `dddd:bb:dd.f`, lower-case hex (see [`pci_bus_id`]).
    pub pci_bus_id: Option<String>,
}

impl std::fmt::Display for Card {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.name)?;
        let mut ids = Vec::new();
        if let Some(p) = &self.pci_bus_id {
            ids.push(format!("PCI {p}"));
        }
        if let Some(u) = &self.uuid {
            ids.push(uuid_text(u));
        }
        if !ids.is_empty() {
            write!(f, " ({})", ids.join(", "))?;
        }
        Ok(())
    }
}

/// A UUID as nvidia-smi prints it: `GPU-xxxxxxxx-xxxx-xxxx-xxxx-xxxxxxxxxxxx`.
pub fn uuid_text(u: &[u8; 16]) -> String {
    let h: String = u.iter().map(|b| format!("{b:02x}")).collect();
    format!("GPU-{}-{}-{}-{}-{}", &h[..8], &h[8..12], &h[12..16], &h[16..20], &h[20..])
}

/// A PCI bus id in one spelling, `dddd:bb:dd.f` lower case: CUDA writes
/// `0000:3B:00.0`, nvidia-smi `00000000:3B:00.0`, wgpu `0000:3b:00.0`; a
/// missing domain is 0. `None` for anything else (wgpu's empty string
/// where the driver has no PCI bus info).
pub fn pci_bus_id(text: &str) -> Option<String> {
    let text = text.trim().to_ascii_lowercase();
    let parts: Vec<&str> = text.split(':').collect();
    let (domain, bus, rest) = match parts[..] {
        [d, b, r] => (u32::from_str_radix(d, 16).ok()?, b, r),
        [b, r] => (0, b, r),
        _ => return None,
    };
    let (device, function) = rest.split_once('.').unwrap_or((rest, "0"));
    let hex = |s: &str, max: u32| u32::from_str_radix(s, 16).ok().filter(|v| *v <= max);
    Some(format!("{domain:04x}:{:02x}:{:02x}.{:x}", hex(bus, 0xff)?, hex(device, 0x1f)?, hex(function, 7)?))
}

/// How the adapter was found to be the card.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Matched {
    Uuid,
    PciBusId,
    /// No CUDA device to match: the N-th adapter in PCI bus order.
    Index,
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CardError {
    #[error("--gpu {requested}: {}", there_are(.cards))]
    NoSuchCard { requested: usize, cards: Vec<Card> },
    #[error("no wgpu adapter is the CUDA device {card} (the adapters: {}); its Vulkan driver may be missing (the NVIDIA ICD) or give neither a device UUID nor a PCI bus id", list(.adapters))]
    NoAdapterIsTheCard { card: Card, adapters: Vec<Card> },
}

fn list(cards: &[Card]) -> String {
    if cards.is_empty() {
        return "none".into();
    }
    cards.iter().enumerate().map(|(k, c)| format!("{k}: {c}")).collect::<Vec<_>>().join("; ")
}

fn there_are(cards: &[Card]) -> String {
    match cards.len() {
        0 => "there is no card here".into(),
        1 => format!("there is one card here, --gpu 0 ({})", list(cards)),
        n => format!("there are {n} cards here, --gpu 0 to {} ({})", n - 1, list(cards)),
    }
}

/// Card `requested` of `cards`, or an error listing them.
pub fn nth(requested: usize, cards: &[Card]) -> Result<&Card, CardError> {
    cards.get(requested).ok_or_else(|| CardError::NoSuchCard { requested, cards: cards.to_vec() })
}

/// Which of `adapters` is `card`: the one with its UUID, else the one with
/// its PCI bus id (a UUID both sides give and that differs is not that card,
/// whatever its bus id says).
pub fn adapter_for(card: &Card, adapters: &[Card]) -> Result<(usize, Matched), CardError> {
    if let Some(u) = card.uuid {
        if let Some(k) = adapters.iter().position(|a| a.uuid == Some(u)) {
            return Ok((k, Matched::Uuid));
        }
    }
    if let Some(p) = &card.pci_bus_id {
        let differs = |a: &Card| matches!((a.uuid, card.uuid), (Some(x), Some(y)) if x != y);
        if let Some(k) = adapters.iter().position(|a| a.pci_bus_id.as_ref() == Some(p) && !differs(a)) {
            return Ok((k, Matched::PciBusId));
        }
    }
    Err(CardError::NoAdapterIsTheCard { card: card.clone(), adapters: adapters.to_vec() })
}

/// Without a CUDA device to match: the adapters' order for `--gpu N`, by PCI
/// bus id (those without one last, by name), as `CUDA_DEVICE_ORDER=PCI_BUS_ID` numbers them.
pub fn pci_order(adapters: &[Card]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..adapters.len()).collect();
    order.sort_by(|&a, &b| {
        let key = |c: &Card| (c.pci_bus_id.is_none(), c.pci_bus_id.clone(), c.name.clone());
        key(&adapters[a]).cmp(&key(&adapters[b]))
    });
    order
}

static REQUESTED: OnceLock<usize> = OnceLock::new();

/// Sets the process's card (`--gpu N`), once, before any device is opened.
pub fn request(ordinal: usize) {
    let _ = REQUESTED.set(ordinal);
}

/// The card asked for: `--gpu N`, else `CLOTHBENCH_GPU`, else none (card 0,
/// and wgpu's own choice where there is one adapter).
pub fn requested() -> Option<usize> {
    REQUESTED.get().copied().or_else(|| std::env::var("CLOTHBENCH_GPU").ok().and_then(|v| v.trim().parse().ok()))
}

/// The CUDA ordinal to open: the card asked for, else 0.
pub fn cuda_ordinal() -> usize {
    requested().unwrap_or(0)
}

/// The CUDA devices, as CUDA numbers them (`None`: no CUDA driver, or it
/// would not start, as on a host without a GPU).
pub fn cuda_cards() -> Option<Vec<Card>> {
    use cudarc::driver::{result, sys};
    // SAFETY: a dlopen attempt only.
    if !unsafe { sys::is_culib_present() } {
        return None;
    }
    result::init().ok()?;
    let n = result::device::get_count().ok()?;
    let card = |ordinal: i32| -> Option<Card> {
        let dev = result::device::get(ordinal).ok()?;
        let attribute = |a: sys::CUdevice_attribute| {
            // SAFETY: `dev` came from the driver just now.
            unsafe { result::device::get_attribute(dev, a) }.ok()
        };
        let pci = match (
            attribute(sys::CUdevice_attribute::CU_DEVICE_ATTRIBUTE_PCI_DOMAIN_ID),
            attribute(sys::CUdevice_attribute::CU_DEVICE_ATTRIBUTE_PCI_BUS_ID),
            attribute(sys::CUdevice_attribute::CU_DEVICE_ATTRIBUTE_PCI_DEVICE_ID),
        ) {
            (Some(d), Some(b), Some(v)) => pci_bus_id(&format!("{d:x}:{b:x}:{v:x}.0")),
            _ => None,
        };
        let uuid = result::device::get_uuid(dev).ok().map(|u| u.bytes.map(|b| b as u8));
        Some(Card { name: result::device::get_name(dev).unwrap_or_else(|_| format!("CUDA device {ordinal}")), uuid, pci_bus_id: pci })
    };
    (0..n).map(card).collect()
}

/// The card a run is on, for its summary and recording.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CardInUse {
    /// `--gpu N`: the CUDA ordinal, or the adapter's place in PCI order.
    pub ordinal: usize,
    pub name: String,
    pub pci_bus_id: Option<String>,
    pub uuid: Option<String>,
    /// How the wgpu adapter was found to be this card (none for CUDA alone).
    pub matched: Option<Matched>,
    /// What the process was given (a sweep's or Ray's assignment).
    pub cuda_visible_devices: Option<String>,
}

impl CardInUse {
    pub fn new(ordinal: usize, card: &Card, matched: Option<Matched>) -> Self {
        Self {
            ordinal,
            name: card.name.clone(),
            pci_bus_id: card.pci_bus_id.clone(),
            uuid: card.uuid.as_ref().map(uuid_text),
            matched,
            cuda_visible_devices: std::env::var("CUDA_VISIBLE_DEVICES").ok(),
        }
    }
}

static OPENED: OnceLock<CardInUse> = OnceLock::new();

/// Notes the card this process opened a device on (the first one counts:
/// a process runs on one card).
pub fn opened_on(card: CardInUse) {
    let _ = OPENED.set(card);
}

/// The card this process opened a device on, for its summary.
pub fn opened() -> Option<&'static CardInUse> {
    OPENED.get()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn card(name: &str, uuid: Option<u8>, pci: Option<&str>) -> Card {
        Card { name: name.into(), uuid: uuid.map(|b| [b; 16]), pci_bus_id: pci.and_then(pci_bus_id) }
    }

    #[test]
    fn pci_bus_ids_of_cuda_nvidia_smi_and_wgpu_are_one_spelling() {
        assert_eq!(pci_bus_id("0000:3B:00.0").as_deref(), Some("0000:3b:00.0"));
        assert_eq!(pci_bus_id("00000000:3B:00.0").as_deref(), Some("0000:3b:00.0"));
        assert_eq!(pci_bus_id("0000:3b:00.0").as_deref(), Some("0000:3b:00.0"));
        assert_eq!(pci_bus_id("3b:00").as_deref(), Some("0000:3b:00.0"));
        assert_eq!(pci_bus_id("0:3b:0.0").as_deref(), Some("0000:3b:00.0"));
        for bad in ["", "lavapipe", "0000:3g:00.0", "0000:3b:40.0", "1:2:3:4"] {
            assert_eq!(pci_bus_id(bad), None, "{bad:?}");
        }
    }

    /// Four cards whose adapters Vulkan lists in another order than CUDA numbers them.
    fn host() -> (Vec<Card>, Vec<Card>) {
        let cuda = vec![
            card("H100 a", Some(1), Some("0000:1b:00.0")),
            card("H100 b", Some(2), Some("0000:43:00.0")),
            card("H100 c", Some(3), Some("0000:52:00.0")),
            card("H100 d", Some(4), Some("0000:9d:00.0")),
        ];
        let vulkan = vec![cuda[2].clone(), cuda[0].clone(), cuda[3].clone(), cuda[1].clone()];
        (cuda, vulkan)
    }

    #[test]
    fn each_cuda_card_finds_its_own_adapter_by_uuid_whatever_the_order() {
        let (cuda, vulkan) = host();
        let found: Vec<usize> = cuda
            .iter()
            .map(|c| adapter_for(c, &vulkan).unwrap())
            .map(|(k, m)| {
                assert_eq!(m, Matched::Uuid);
                k
            })
            .collect();
        assert_eq!(found, [1, 3, 0, 2]);
        for (c, k) in cuda.iter().zip(found) {
            assert_eq!(&vulkan[k], c);
        }
    }

    #[test]
    fn without_uuids_the_pci_bus_id_decides_and_a_different_uuid_is_never_taken() {
        let (cuda, mut vulkan) = host();
        vulkan.iter_mut().for_each(|a| a.uuid = None);
        assert_eq!(adapter_for(&cuda[1], &vulkan), Ok((3, Matched::PciBusId)));
        // Same bus id, another card's UUID: not this card.
        let (cuda, mut vulkan) = host();
        vulkan[3].uuid = Some([9; 16]);
        assert!(matches!(adapter_for(&cuda[1], &vulkan), Err(CardError::NoAdapterIsTheCard { .. })));
    }

    #[test]
    fn a_card_vulkan_does_not_list_is_an_error_naming_every_adapter() {
        let (cuda, mut vulkan) = host();
        vulkan.remove(3); // card b's adapter is missing
        let e = adapter_for(&cuda[1], &vulkan).unwrap_err().to_string();
        assert!(e.contains("H100 b (PCI 0000:43:00.0, GPU-02020202-0202-0202-0202-020202020202)"), "{e}");
        assert!(e.contains("0: H100 c") && e.contains("2: H100 d") && !e.contains("3: "), "{e}");
        assert!(adapter_for(&cuda[0], &vulkan).is_ok(), "the others are still found");
    }

    #[test]
    fn a_card_past_the_last_names_the_cards_there_are() {
        let one = [card("NVIDIA H100 80GB HBM3", Some(7), Some("0000:3b:00.0"))];
        let e = nth(1, &one).unwrap_err().to_string();
        assert!(e.starts_with("--gpu 1: there is one card here, --gpu 0 (0: NVIDIA H100 80GB HBM3 (PCI 0000:3b:00.0"), "{e}");
        assert_eq!(nth(0, &one).unwrap().name, "NVIDIA H100 80GB HBM3");
        assert_eq!(nth(0, &[]).unwrap_err().to_string(), "--gpu 0: there is no card here");
        let (cuda, _) = host();
        assert!(nth(4, &cuda).unwrap_err().to_string().contains("there are 4 cards here, --gpu 0 to 3"));
    }

    #[test]
    fn without_cuda_adapters_are_numbered_in_pci_order() {
        let (_, vulkan) = host();
        let mut with_unknown = vulkan.clone();
        with_unknown.insert(0, card("llvmpipe", None, None));
        let order = pci_order(&with_unknown);
        let names: Vec<&str> = order.iter().map(|&k| with_unknown[k].name.as_str()).collect();
        assert_eq!(names, ["H100 a", "H100 b", "H100 c", "H100 d", "llvmpipe"]);
    }
}
