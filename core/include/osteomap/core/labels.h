#pragma once
//! \file labels.h
//! \brief Names of bone labels under the label conventions osteomap knows (VerSe, TotalSegmentator, and the
//! wrist phantom's own: 1 scaphoid … 8 hamate, 9 radius, 10 ulna, 11–15 mc1–mc5, see
//! algorithms/wrist_phantom.h).
#include <array>
#include <optional>
#include <string>

#include "osteomap/core/enum_names.h"

namespace osteomap {

//! Verse: VerSe ids (1–7 C1–C7, 8–19 T1–T12, 20–25 L1–L6, 26 sacrum, 28 T13), and the labels that SPINEPS /
//! TPTBox vertebra masks add to them: 100 + id the intervertebral disc below vertebra id ("C5_disc"), 200 +
//! id the endplates around that disc ("C5_endplates": in the TPTBox sample, 205 touches C5, C6 and the disc
//! 105 between them); named, not vertebrae (a spine analysis ignores them: each vertebra is its label id
//! alone, since an endplate label holds parts of two vertebrae); TotalSeg: TotalSegmentator v2
//! `total` (CT; 26 S1, 27–31 L5–L1, 32–43 T12–T1, 44–50 C7–C1, ribs, organs); TotalMr: TotalSegmentator v2
//! `total_mr` (MR; 18 sacrum, 19 all vertebrae as ONE label, 20 intervertebral discs, organs and muscles:
//! it names bones but no vertebral level, so it cannot feed a per-vertebra analysis); Wrist: the wrist
//! phantom's carpal ids.
enum class LabelConvention { None, Verse, TotalSeg, TotalMr, Wrist };
template <>
struct EnumNames<LabelConvention> {
  static constexpr const char* what = "label convention";
  static constexpr std::array<EnumName<LabelConvention>, 5> names{{{LabelConvention::Verse, "verse"},
                                                                   {LabelConvention::TotalSeg, "totalseg"},
                                                                   {LabelConvention::TotalMr, "total_mr"},
                                                                   {LabelConvention::Wrist, "wrist"},
                                                                   {LabelConvention::None, "none"}}};
};

//! Parses "verse", "totalseg", "total_mr", "wrist" or "none" (parse_enum). \throw InvalidOption otherwise.
LabelConvention parse_label_convention(const std::string& s);

//! Anatomical name of a label ("L3", "T12", "C1", "S1", "rib_left_3", "femur_left", "scaphoid"), or nullopt
//! when the convention does not name it (or is None).
std::optional<std::string> label_name(int label, LabelConvention convention);

//! True when the label is one vertebra (C1–L6, T13, S1) under the convention (never under TotalMr, whose
//! label 19 holds every vertebra: see is_merged_vertebrae).
bool is_vertebra(int label, LabelConvention convention);

//! True when the label holds the vertebrae of several levels as one (TotalMr 19).
bool is_merged_vertebrae(int label, LabelConvention convention);
//! Position along the spine in VerSe ids (C1 = 1 … T12 = 19, T13 = 19.5, L1 = 20 … L6 = 25, S1 = 26), for a
//! vertebra of any convention (matched by name); the label itself when the convention does not name it as a
//! vertebra. Used to order vertebrae cranio-caudally and to detrend along the spine.
double spine_level(int label, LabelConvention convention);

//! TotalSegmentator's own class name of a label under TotalSeg (`total`) or TotalMr (`total_mr`): the name of
//! its mask file in TotalSegmentator's output folder (`vertebrae_L1`, `vertebrae_S1`, `liver`, `aorta`),
//! which differs from label_name for the vertebrae only ("L1", "S1"). nullopt for other conventions or ids.
std::optional<std::string> totalseg_class_name(int label, LabelConvention task);

//! The label of a TotalSegmentator class name under TotalSeg or TotalMr, or nullopt.
std::optional<int> totalseg_class_id(const std::string& class_name, LabelConvention task);

//! File stem for a label: its name when known, else "label_<N>".
std::string label_stem(int label, LabelConvention convention);

}  // namespace osteomap
