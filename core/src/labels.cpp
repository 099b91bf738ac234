#include "osteomap/core/labels.h"

#include <map>

#include "osteomap/core/errors.h"

namespace osteomap {

LabelConvention parse_label_convention(const std::string& s) {
  return parse_enum<LabelConvention>(s);
}

namespace {

// VerSe: 1–7 C1–C7, 8–19 T1–T12, 20–25 L1–L6, 26 sacrum, 28 T13.
std::optional<std::string> verse_vertebra_name(int l) {
  if (l >= 1 && l <= 7) return "C" + std::to_string(l);
  if (l >= 8 && l <= 19) return "T" + std::to_string(l - 7);
  if (l >= 20 && l <= 25) return "L" + std::to_string(l - 19);
  if (l == 28) return std::string("T13");
  return std::nullopt;
}

// VerSe ids, and the SPINEPS / TPTBox vertebra masks' additions (github.com/Hendrik-code/TPTBox, its
// vertebra-mask convention): 100 + id the intervertebral disc below vertebra id, 200 + id the endplates
// around that disc (of id and of the vertebra below: the TPTBox sample's 205 touches C5, C6 and 105).
std::optional<std::string> verse_name(int l) {
  if (l == 26) return std::string("sacrum");
  if (l > 200 && l <= 228) {
    if (auto v = verse_vertebra_name(l - 200)) return *v + "_endplates";
  } else if (l > 100 && l <= 128) {
    if (auto v = verse_vertebra_name(l - 100)) return *v + "_disc";
  }
  return verse_vertebra_name(l);
}

// The class lists of TotalSegmentator v2 are its `class_map["total"]` and `class_map["total_mr"]` in
// totalsegmentator/map_to_binary.py (github.com/wasserth/TotalSegmentator); the tables below follow them id
// for id, with the vertebrae named by level ("L1" for its class "vertebrae_L1"). TotalSegmentator v2 `total`
// task (117 classes): 1–24 abdominal and thoracic organs, 25 sacrum, 26 S1, 27 L5 … 31 L1, 32 T12 … 43 T1, 44
// C7 … 50 C1, 51–68 heart and vessels, 69/70 humerus, 71/72 scapula, 73/74 clavicle, 75/76 femur, 77/78 hip,
// 79 spinal cord, 80–89 muscles, 90 brain, 91 skull, 92–103 left ribs 1–12, 104–115 right ribs 1–12, 116
// sternum, 117 costal cartilages.
std::optional<std::string> totalseg_name(int l) {
  static const char* const organs[] = {"spleen",
                                       "kidney_right",
                                       "kidney_left",
                                       "gallbladder",
                                       "liver",
                                       "stomach",
                                       "pancreas",
                                       "adrenal_gland_right",
                                       "adrenal_gland_left",
                                       "lung_upper_lobe_left",
                                       "lung_lower_lobe_left",
                                       "lung_upper_lobe_right",
                                       "lung_middle_lobe_right",
                                       "lung_lower_lobe_right",
                                       "esophagus",
                                       "trachea",
                                       "thyroid_gland",
                                       "small_bowel",
                                       "duodenum",
                                       "colon",
                                       "urinary_bladder",
                                       "prostate",
                                       "kidney_cyst_left",
                                       "kidney_cyst_right"};
  static const char* const vessels[] = {"heart",
                                        "aorta",
                                        "pulmonary_vein",
                                        "brachiocephalic_trunk",
                                        "subclavian_artery_right",
                                        "subclavian_artery_left",
                                        "common_carotid_artery_right",
                                        "common_carotid_artery_left",
                                        "brachiocephalic_vein_left",
                                        "brachiocephalic_vein_right",
                                        "atrial_appendage_left",
                                        "superior_vena_cava",
                                        "inferior_vena_cava",
                                        "portal_vein_and_splenic_vein",
                                        "iliac_artery_left",
                                        "iliac_artery_right",
                                        "iliac_vena_left",
                                        "iliac_vena_right"};
  static const char* const soft[] = {"spinal_cord",
                                     "gluteus_maximus_left",
                                     "gluteus_maximus_right",
                                     "gluteus_medius_left",
                                     "gluteus_medius_right",
                                     "gluteus_minimus_left",
                                     "gluteus_minimus_right",
                                     "autochthon_left",
                                     "autochthon_right",
                                     "iliopsoas_left",
                                     "iliopsoas_right",
                                     "brain",
                                     "skull"};
  if (l >= 1 && l <= 24) return std::string(organs[l - 1]);
  if (l >= 51 && l <= 68) return std::string(vessels[l - 51]);
  if (l >= 79 && l <= 91) return std::string(soft[l - 79]);
  if (l == 25) return std::string("sacrum");
  if (l == 26) return std::string("S1");
  if (l >= 27 && l <= 31) return "L" + std::to_string(32 - l);
  if (l >= 32 && l <= 43) return "T" + std::to_string(44 - l);
  if (l >= 44 && l <= 50) return "C" + std::to_string(51 - l);
  switch (l) {
    case 69:
      return std::string("humerus_left");
    case 70:
      return std::string("humerus_right");
    case 71:
      return std::string("scapula_left");
    case 72:
      return std::string("scapula_right");
    case 73:
      return std::string("clavicula_left");
    case 74:
      return std::string("clavicula_right");
    case 75:
      return std::string("femur_left");
    case 76:
      return std::string("femur_right");
    case 77:
      return std::string("hip_left");
    case 78:
      return std::string("hip_right");
    case 116:
      return std::string("sternum");
    case 117:
      return std::string("costal_cartilages");
    default:
      break;
  }
  if (l >= 92 && l <= 103) return "rib_left_" + std::to_string(l - 91);
  if (l >= 104 && l <= 115) return "rib_right_" + std::to_string(l - 103);
  return std::nullopt;
}

// TotalSegmentator v2 `total_mr` task (MR): 1–50.
std::optional<std::string> total_mr_name(int l) {
  static const char* const names[] = {"spleen",
                                      "kidney_right",
                                      "kidney_left",
                                      "gallbladder",
                                      "liver",
                                      "stomach",
                                      "pancreas",
                                      "adrenal_gland_right",
                                      "adrenal_gland_left",
                                      "lung_left",
                                      "lung_right",
                                      "esophagus",
                                      "small_bowel",
                                      "duodenum",
                                      "colon",
                                      "urinary_bladder",
                                      "prostate",
                                      "sacrum",
                                      "vertebrae",
                                      "intervertebral_discs",
                                      "spinal_cord",
                                      "heart",
                                      "aorta",
                                      "inferior_vena_cava",
                                      "portal_vein_and_splenic_vein",
                                      "iliac_artery_left",
                                      "iliac_artery_right",
                                      "iliac_vena_left",
                                      "iliac_vena_right",
                                      "humerus_left",
                                      "humerus_right",
                                      "scapula_left",
                                      "scapula_right",
                                      "clavicula_left",
                                      "clavicula_right",
                                      "femur_left",
                                      "femur_right",
                                      "hip_left",
                                      "hip_right",
                                      "gluteus_maximus_left",
                                      "gluteus_maximus_right",
                                      "gluteus_medius_left",
                                      "gluteus_medius_right",
                                      "gluteus_minimus_left",
                                      "gluteus_minimus_right",
                                      "autochthon_left",
                                      "autochthon_right",
                                      "iliopsoas_left",
                                      "iliopsoas_right",
                                      "brain"};
  if (l >= 1 && l <= 50) return std::string(names[l - 1]);
  return std::nullopt;
}

// The wrist phantom (algorithms/wrist_phantom.h): 1–8 carpal bones, 9 radius, 10 ulna, 11–15 metacarpal
// bases.
std::optional<std::string> wrist_name(int l) {
  static const char* const names[] = {"scaphoid",  "lunate",   "triquetrum", "pisiform", "trapezium",
                                      "trapezoid", "capitate", "hamate",     "radius",   "ulna",
                                      "mc1",       "mc2",      "mc3",        "mc4",      "mc5"};
  if (l >= 1 && l <= 15) return std::string(names[l - 1]);
  return std::nullopt;
}

}  // namespace

std::optional<std::string> label_name(int label, LabelConvention c) {
  switch (c) {
    case LabelConvention::Verse:
      return verse_name(label);
    case LabelConvention::TotalSeg:
      return totalseg_name(label);
    case LabelConvention::TotalMr:
      return total_mr_name(label);
    case LabelConvention::Wrist:
      return wrist_name(label);
    case LabelConvention::None:
      break;
  }
  return std::nullopt;
}

bool is_vertebra(int label, LabelConvention c) {
  switch (c) {
    case LabelConvention::Verse:
      return (label >= 1 && label <= 25) || label == 28;
    case LabelConvention::TotalSeg:
      return label >= 26 && label <= 50;
    case LabelConvention::TotalMr:
    case LabelConvention::Wrist:
    case LabelConvention::None:
      break;
  }
  return false;
}

bool is_merged_vertebrae(int label, LabelConvention c) {
  return c == LabelConvention::TotalMr && label == 19;
}

double spine_level(int label, LabelConvention conv) {
  static const std::map<std::string, double> by_name = [] {
    std::map<std::string, double> m;
    for (int l = 1; l <= 28; ++l)
      if (auto n = label_name(l, LabelConvention::Verse)) m[*n] = l == 28 ? 19.5 : double(l);
    m["S1"] = 26.0;
    return m;
  }();
  if (auto n = label_name(label, conv))
    if (auto it = by_name.find(*n); it != by_name.end()) return it->second;
  return double(label);
}

std::optional<std::string> totalseg_class_name(int label, LabelConvention task) {
  if (task == LabelConvention::TotalSeg && label >= 26 && label <= 50)
    return "vertebrae_" + *totalseg_name(label);
  if (task == LabelConvention::TotalSeg || task == LabelConvention::TotalMr) return label_name(label, task);
  return std::nullopt;
}

std::optional<int> totalseg_class_id(const std::string& class_name, LabelConvention task) {
  static const auto tables = [] {
    std::map<LabelConvention, std::map<std::string, int>> t;
    for (LabelConvention c : {LabelConvention::TotalSeg, LabelConvention::TotalMr})
      for (int l = 1; l <= 117; ++l)
        if (auto n = totalseg_class_name(l, c)) t[c][*n] = l;
    return t;
  }();
  const auto t = tables.find(task);
  if (t == tables.end()) return std::nullopt;
  const auto it = t->second.find(class_name);
  if (it == t->second.end()) return std::nullopt;
  return it->second;
}

std::string label_stem(int label, LabelConvention c) {
  const auto n = label_name(label, c);
  return n ? *n : "label_" + std::to_string(label);
}

}  // namespace osteomap
