//! The messages of the SITL's DataFlash log: ArduPilot's `LogStructure` entries (id, name,
//! format, labels, units, multipliers) and the UNIT and MULT tables they refer to.

pub(super) use holdfast_mav::dataflash::{field_size, FMT_TYPE, HEAD};

/// One message type: ArduPilot's `LogStructure` entry (id, name, format, labels).
pub(super) struct Def {
    pub id: u8,
    pub name: &'static str,
    pub format: &'static str,
    pub labels: &'static str,
    /// Unit and multiplier ids per field (FMTU; `log_Units`, `log_Multipliers`).
    pub units: &'static str,
    pub mults: &'static str,
}

pub(super) const FMT: Def = Def {
    id: FMT_TYPE,
    name: "FMT",
    format: "BBnNZ",
    labels: "Type,Length,Name,Format,Columns",
    units: "-b---",
    mults: "-----",
};
pub(super) const PARM: Def = Def {
    id: 32,
    name: "PARM",
    format: "QNff",
    labels: "TimeUS,Name,Value,Default",
    units: "s---",
    mults: "F---",
};
pub(super) const XKF1: Def = Def {
    id: 34,
    name: "XKF1",
    format: "QBccCfffffffccce",
    labels: "TimeUS,C,Roll,Pitch,Yaw,VN,VE,VD,dPD,PN,PE,PD,GX,GY,GZ,OH",
    units: "s#ddhnnnnmmmkkkm",
    mults: "F-BBB0000000BBBB",
};
pub(super) const MSG: Def = Def {
    id: 35,
    name: "MSG",
    format: "QZ",
    labels: "TimeUS,Message",
    units: "s-",
    mults: "F-",
};
pub(super) const RCIN: Def = Def {
    id: 36,
    name: "RCIN",
    format: "QHHHHHHHHHHHHHH",
    labels: "TimeUS,C1,C2,C3,C4,C5,C6,C7,C8,C9,C10,C11,C12,C13,C14",
    units: "sYYYYYYYYYYYYYY",
    mults: "F--------------",
};
pub(super) const RCOU: Def = Def {
    id: 38,
    name: "RCOU",
    format: "QHHHHHHHHHHHHHH",
    labels: "TimeUS,C1,C2,C3,C4,C5,C6,C7,C8,C9,C10,C11,C12,C13,C14",
    units: "sYYYYYYYYYYYYYY",
    mults: "F--------------",
};
pub(super) const ATT: Def = Def {
    id: 44,
    name: "ATT",
    format: "QccccCCCCB",
    labels: "TimeUS,DesRoll,Roll,DesPitch,Pitch,DesYaw,Yaw,ErrRP,ErrYaw,AEKF",
    units: "sddddhhdh-",
    mults: "FBBBBBBBB-",
};
pub(super) const POS: Def = Def {
    id: 46,
    name: "POS",
    format: "QLLfff",
    labels: "TimeUS,Lat,Lng,Alt,RelHomeAlt,RelOriginAlt",
    units: "sDUmmm",
    mults: "FGG000",
};
pub(super) const GPS: Def = Def {
    id: 56,
    name: "GPS",
    format: "QBBIHBcLLeffffB",
    labels: "TimeUS,I,Status,GMS,GWk,NSats,HDop,Lat,Lng,Alt,Spd,GCrs,VZ,Yaw,U",
    units: "s#-s-S-DUmnhnh-",
    mults: "F--C-0BGGB000--",
};
pub(super) const MODE: Def = Def {
    id: 63,
    name: "MODE",
    format: "QMBB",
    labels: "TimeUS,Mode,ModeNum,Rsn",
    units: "s---",
    mults: "F---",
};
pub(super) const IMU: Def = Def {
    id: 131,
    name: "IMU",
    format: "QBffffffIIfBBHH",
    labels: "TimeUS,I,GyrX,GyrY,GyrZ,AccX,AccY,AccZ,EG,EA,T,GH,AH,GHz,AHz",
    units: "s#EEEooo--O--zz",
    mults: "F-000000-----00",
};

pub(super) const UNIT: Def = Def {
    id: 60,
    name: "UNIT",
    format: "QbZ",
    labels: "TimeUS,Id,Label",
    units: "s--",
    mults: "F--",
};
pub(super) const FMTU: Def = Def {
    id: 61,
    name: "FMTU",
    format: "QBNN",
    labels: "TimeUS,FmtType,UnitIds,MultIds",
    units: "s---",
    mults: "F---",
};
pub(super) const MULT: Def = Def {
    id: 62,
    name: "MULT",
    format: "Qbd",
    labels: "TimeUS,Id,Mult",
    units: "s--",
    mults: "F--",
};

pub(super) const DEFS: [&Def; 14] = [
    &FMT, &UNIT, &FMTU, &MULT, &PARM, &XKF1, &MSG, &RCIN, &RCOU, &ATT, &POS, &GPS, &MODE, &IMU,
];

/// The units these messages use (`log_Units` in AP_Logger/LogStructure.h).
pub(super) const UNITS: [(u8, &str); 17] = [
    (b'-', ""),
    (b'#', "instance"),
    (b'b', "B"),
    (b'd', "deg"),
    (b'D', "deglatitude"),
    (b'E', "rad/s"),
    (b'h', "degheading"),
    (b'k', "deg/s"),
    (b'm', "m"),
    (b'n', "m/s"),
    (b'o', "m/s/s"),
    (b'O', "degC"),
    (b's', "s"),
    (b'S', "satellites"),
    (b'U', "deglongitude"),
    (b'Y', "us"),
    (b'z', "Hz"),
];

/// The multipliers these messages use (`log_Multipliers`).
pub(super) const MULTS: [(u8, f64); 7] = [
    (b'-', 0.0),
    (b'0', 1.0),
    (b'B', 1e-2),
    (b'C', 1e-3),
    (b'F', 1e-6),
    (b'G', 1e-7),
    (b'?', 1.0),
];

pub(super) fn record_len(format: &str) -> usize {
    3 + format
        .bytes()
        .map(|c| field_size(c).expect("formats of this module are valid"))
        .sum::<usize>()
}
