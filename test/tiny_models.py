"""Builders of tiny random-weight transformers models for tests, benchmarks and the GPU check.

No pretrained weights are reachable offline, so every test of the model backends builds a tiny model
from its config, saves it with ``save_pretrained`` (safetensors) and loads it back *by path*, through
the same code path a user's ``recognizer.model`` / ``segmenter.model`` takes. Config constraints found
for these tiny models are noted at each builder (and in docs/backends.md). Random weights give arbitrary boxes and masks: tests check plumbing
(mapping, thresholds, ids, memory), never accuracy.
"""

from __future__ import annotations

from pathlib import Path

import torch

# Words the tiny tokenizers know; test phrases must be built from these.
WORDS = ["car", "red", "truck", "person", "bus", "boat", "a", "photo", "of"]


def _seed(seed: int) -> None:
    torch.manual_seed(seed)


def clip_tokenizer(cls: type, max_length: int) -> object:
    """In-memory CLIP BPE tokenizer whose merges build each word of ``WORDS`` from its characters.

    bos must not have id 0 and eos must not be id 2 (found by trial); vocab size stays under 64.
    """
    vocab = {"!": 0, "<pad>": 1, "<unk>": 2, "<|startoftext|>": 3, "<|endoftext|>": 4}
    merges: list[tuple[str, str]] = []
    for word in WORDS:
        pieces = list(word[:-1]) + [word[-1] + "</w>"]
        for piece in pieces:
            vocab.setdefault(piece, len(vocab))
        cur = pieces[0]
        for piece in pieces[1:]:
            if (cur, piece) not in merges:
                merges.append((cur, piece))
            cur += piece
            vocab.setdefault(cur, len(vocab))
    tokenizer = cls(vocab=vocab, merges=merges, unk_token="<unk>", pad_token="<pad>",
                    bos_token="<|startoftext|>", eos_token="<|endoftext|>")
    tokenizer.model_max_length = max_length
    return tokenizer


def build_grounding_dino(out_dir: str | Path, image_size: int = 128, seed: int = 0) -> Path:
    """Tiny GroundingDinoForObjectDetection + processor (BERT word-level tokenizer in memory)."""
    from transformers import (
        BertConfig,
        BertTokenizer,
        GroundingDinoConfig,
        GroundingDinoForObjectDetection,
        GroundingDinoImageProcessorPil,
        GroundingDinoProcessor,
        SwinConfig,
    )

    _seed(seed)
    out = Path(out_dir)
    backbone = SwinConfig(
        embed_dim=16, depths=[1, 1, 1, 1], num_heads=[1, 1, 1, 1], window_size=4, image_size=image_size,
        out_features=["stage2", "stage3", "stage4"], out_indices=[2, 3, 4],
    )
    text = BertConfig(hidden_size=32, num_hidden_layers=1, num_attention_heads=2, intermediate_size=64,
                      vocab_size=32, max_position_embeddings=64)
    config = GroundingDinoConfig(
        backbone_config=backbone, text_config=text, d_model=32, encoder_layers=1, decoder_layers=2,
        encoder_ffn_dim=64, decoder_ffn_dim=64, encoder_attention_heads=2, decoder_attention_heads=2,
        num_queries=30, num_feature_levels=4, encoder_n_points=2, decoder_n_points=2, max_text_len=32,
    )
    model = GroundingDinoForObjectDetection(config).eval()
    vocab = ["[PAD]", "[UNK]", "[CLS]", "[SEP]", "[MASK]", "."] + WORDS
    tokenizer = BertTokenizer(vocab={w: i for i, w in enumerate(vocab)}, do_lower_case=True)
    image_processor = GroundingDinoImageProcessorPil(
        size={"shortest_edge": image_size, "longest_edge": image_size}
    )
    processor = GroundingDinoProcessor(image_processor=image_processor, tokenizer=tokenizer)
    model.save_pretrained(out, safe_serialization=True)
    processor.save_pretrained(out)
    return out


def build_owlv2(out_dir: str | Path, image_size: int = 96, seed: int = 0) -> Path:
    """Tiny Owlv2ForObjectDetection + processor (CLIP BPE tokenizer with a word-level vocab)."""
    from transformers import (
        CLIPTokenizer,
        Owlv2Config,
        Owlv2ForObjectDetection,
        Owlv2ImageProcessorPil,
        Owlv2Processor,
    )

    _seed(seed)
    out = Path(out_dir)
    text_cfg = {"hidden_size": 32, "intermediate_size": 64, "num_hidden_layers": 1, "num_attention_heads": 2,
                "vocab_size": 64, "max_position_embeddings": 16, "bos_token_id": 3, "eos_token_id": 4,
                "pad_token_id": 1}
    vision_cfg = {"hidden_size": 32, "intermediate_size": 64, "num_hidden_layers": 1, "num_attention_heads": 2,
                  "image_size": image_size, "patch_size": 16}
    config = Owlv2Config(text_config=text_cfg, vision_config=vision_cfg, projection_dim=32)
    model = Owlv2ForObjectDetection(config).eval()
    tokenizer = clip_tokenizer(CLIPTokenizer, max_length=16)
    image_processor = Owlv2ImageProcessorPil(size={"height": image_size, "width": image_size})
    processor = Owlv2Processor(image_processor=image_processor, tokenizer=tokenizer)
    model.save_pretrained(out, safe_serialization=True)
    processor.save_pretrained(out)
    return out


def _keep_objects(model: object) -> None:
    """Object-score bias +2: random weights score "no object" about half the time, which blanks every
    propagated mask; with it the tracker keeps the objects it is prompted with. A choice of tiny model,
    not output faking: masks and scores still come from the forward pass."""
    with torch.no_grad():
        model.mask_decoder.pred_obj_score_head.proj_out.bias.fill_(2.0)  # type: ignore[attr-defined]


def _sam2_parts(image_size: int) -> dict:
    """Shared tiny Hiera + heads for Sam2Video (hidden 128, memory channels 64; smaller ones fail)."""
    from transformers import Sam2HieraDetConfig, Sam2VisionConfig

    s4, s8, s16 = image_size // 4, image_size // 8, image_size // 16
    hiera = Sam2HieraDetConfig(
        hidden_size=16, embed_dim_per_stage=[16, 32, 64, 128], blocks_per_stage=[1, 1, 2, 1],
        num_attention_heads_per_stage=[1, 1, 1, 1], global_attention_blocks=[3],
        window_size_per_stage=[4, 4, 4, 4], window_positional_embedding_background_size=[4, 4],
        image_size=[image_size, image_size],
    )
    vision = Sam2VisionConfig(backbone_config=hiera, backbone_channel_list=[128, 64, 32, 16],
                              backbone_feature_sizes=[[s4, s4], [s8, s8], [s16, s16]], fpn_hidden_size=128)
    return {"vision": vision, "s16": s16}


def build_sam2_video(out_dir: str | Path, image_size: int = 128, seed: int = 0) -> Path:
    """Tiny Sam2VideoModel + Sam2VideoProcessor at ``image_size`` input (multiple of 32)."""
    from transformers import (
        Sam2ImageProcessor,
        Sam2VideoConfig,
        Sam2VideoMaskDecoderConfig,
        Sam2VideoModel,
        Sam2VideoProcessor,
        Sam2VideoPromptEncoderConfig,
        Sam2VideoVideoProcessor,
    )

    _seed(seed)
    out = Path(out_dir)
    parts = _sam2_parts(image_size)
    config = Sam2VideoConfig(
        vision_config=parts["vision"],
        prompt_encoder_config=Sam2VideoPromptEncoderConfig(hidden_size=128, image_size=image_size),
        mask_decoder_config=Sam2VideoMaskDecoderConfig(hidden_size=128, mlp_dim=128, num_attention_heads=2,
                                                       iou_head_hidden_dim=64),
        image_size=image_size, memory_attention_hidden_size=128, memory_attention_num_layers=1,
        memory_attention_feed_forward_hidden_size=128, memory_attention_rope_feat_sizes=[parts["s16"]] * 2,
        memory_encoder_hidden_size=128, memory_encoder_output_channels=64, mask_downsampler_embed_dim=128,
        memory_fuser_embed_dim=128, memory_fuser_intermediate_dim=128,
    )
    model = Sam2VideoModel(config).eval()
    _keep_objects(model)
    size = {"height": image_size, "width": image_size}
    processor = Sam2VideoProcessor(image_processor=Sam2ImageProcessor(size=size),
                                   video_processor=Sam2VideoVideoProcessor(size=size))
    model.save_pretrained(out, safe_serialization=True)
    processor.save_pretrained(out)
    return out


def _sam3_vit(image_size: int):
    from transformers import Sam3VisionConfig, Sam3ViTConfig

    p = image_size // 14
    vit = Sam3ViTConfig(hidden_size=64, intermediate_size=128, num_hidden_layers=2, num_attention_heads=2,
                        global_attn_indexes=[1], image_size=image_size, window_size=p // 2,
                        pretrain_image_size=image_size)
    return Sam3VisionConfig(backbone_config=vit, fpn_hidden_size=128,
                            backbone_feature_sizes=[[4 * p, 4 * p], [2 * p, 2 * p], [p, p]])


def build_sam3_tracker_video(out_dir: str | Path, image_size: int = 224, seed: int = 0) -> Path:
    """Tiny Sam3TrackerVideoModel + processor at ``image_size`` input (multiple of 28)."""
    from transformers import (
        Sam2VideoVideoProcessor,
        Sam3ImageProcessor,
        Sam3TrackerVideoConfig,
        Sam3TrackerVideoMaskDecoderConfig,
        Sam3TrackerVideoModel,
        Sam3TrackerVideoProcessor,
        Sam3TrackerVideoPromptEncoderConfig,
    )

    _seed(seed)
    out = Path(out_dir)
    p = image_size // 14
    config = Sam3TrackerVideoConfig(
        vision_config=_sam3_vit(image_size),
        prompt_encoder_config=Sam3TrackerVideoPromptEncoderConfig(hidden_size=128, image_size=image_size),
        mask_decoder_config=Sam3TrackerVideoMaskDecoderConfig(hidden_size=128, mlp_dim=128, num_attention_heads=2,
                                                              iou_head_hidden_dim=64),
        memory_attention_hidden_size=128, memory_attention_num_layers=1,
        memory_attention_feed_forward_hidden_size=128, memory_attention_rope_feat_sizes=[p, p],
        memory_encoder_hidden_size=128, memory_encoder_output_channels=64, mask_downsampler_embed_dim=128,
        memory_fuser_embed_dim=128, memory_fuser_intermediate_dim=128, image_size=image_size,
    )
    model = Sam3TrackerVideoModel(config).eval()
    _keep_objects(model)
    size = {"height": image_size, "width": image_size}
    processor = Sam3TrackerVideoProcessor(image_processor=Sam3ImageProcessor(size=size),
                                          video_processor=Sam2VideoVideoProcessor(size=size))
    model.save_pretrained(out, safe_serialization=True)
    processor.save_pretrained(out)
    return out


def build_sam3(out_dir: str | Path, image_size: int = 224, seed: int = 0) -> Path:
    """Tiny Sam3Model (concept detector) + Sam3Processor with a word-level CLIP tokenizer."""
    from transformers import CLIPTokenizer, Sam3Config, Sam3ImageProcessor, Sam3Model, Sam3Processor

    _seed(seed)
    out = Path(out_dir)
    text = {"vocab_size": 64, "hidden_size": 32, "intermediate_size": 64, "projection_dim": 32,
            "num_hidden_layers": 1, "num_attention_heads": 2, "max_position_embeddings": 32,
            "bos_token_id": 3, "eos_token_id": 4, "pad_token_id": 1}
    small = {"hidden_size": 128, "num_attention_heads": 2, "intermediate_size": 128}
    config = Sam3Config(
        vision_config=_sam3_vit(image_size), text_config=text,
        geometry_encoder_config={**small, "num_layers": 1},
        detr_encoder_config={**small, "num_layers": 1},
        detr_decoder_config={**small, "num_layers": 1, "num_queries": 20},
        mask_decoder_config={"hidden_size": 128, "num_attention_heads": 2},
    )
    model = Sam3Model(config).eval()
    tokenizer = clip_tokenizer(CLIPTokenizer, max_length=32)
    processor = Sam3Processor(image_processor=Sam3ImageProcessor(size={"height": image_size, "width": image_size}),
                              tokenizer=tokenizer)
    model.save_pretrained(out, safe_serialization=True)
    processor.save_pretrained(out)
    return out


def build_sam3_video(out_dir: str | Path, image_size: int = 224, seed: int = 0) -> Path:
    """Tiny Sam3VideoModel (SAM3 detector + tracker, as the facebook/sam3 checkpoint) + Sam3VideoProcessor.

    The same directory loads as the SAM3 recognizer (Sam3Model) and the SAM3 tracker segmenter
    (Sam3TrackerVideoModel), like the real "sam3_video" checkpoint.
    """
    from transformers import (
        CLIPTokenizer,
        Sam2VideoVideoProcessor,
        Sam3Config,
        Sam3ImageProcessor,
        Sam3TrackerVideoConfig,
        Sam3TrackerVideoMaskDecoderConfig,
        Sam3TrackerVideoPromptEncoderConfig,
        Sam3VideoConfig,
        Sam3VideoModel,
        Sam3VideoProcessor,
    )

    _seed(seed)
    out = Path(out_dir)
    p = image_size // 14
    text = {"vocab_size": 64, "hidden_size": 32, "intermediate_size": 64, "projection_dim": 32,
            "num_hidden_layers": 1, "num_attention_heads": 2, "max_position_embeddings": 32,
            "bos_token_id": 3, "eos_token_id": 4, "pad_token_id": 1}
    small = {"hidden_size": 128, "num_attention_heads": 2, "intermediate_size": 128}
    detector = Sam3Config(
        vision_config=_sam3_vit(image_size), text_config=text,
        geometry_encoder_config={**small, "num_layers": 1}, detr_encoder_config={**small, "num_layers": 1},
        detr_decoder_config={**small, "num_layers": 1, "num_queries": 20},
        mask_decoder_config={"hidden_size": 128, "num_attention_heads": 2},
    )
    tracker = Sam3TrackerVideoConfig(
        vision_config=_sam3_vit(image_size),
        prompt_encoder_config=Sam3TrackerVideoPromptEncoderConfig(hidden_size=128, image_size=image_size),
        mask_decoder_config=Sam3TrackerVideoMaskDecoderConfig(hidden_size=128, mlp_dim=128, num_attention_heads=2,
                                                              iou_head_hidden_dim=64),
        memory_attention_hidden_size=128, memory_attention_num_layers=1,
        memory_attention_feed_forward_hidden_size=128, memory_attention_rope_feat_sizes=[p, p],
        memory_encoder_hidden_size=128, memory_encoder_output_channels=64, mask_downsampler_embed_dim=128,
        memory_fuser_embed_dim=128, memory_fuser_intermediate_dim=128, image_size=image_size,
    )
    config = Sam3VideoConfig(detector_config=detector, tracker_config=tracker, low_res_mask_size=4 * p,
                             hotstart_delay=0)
    model = Sam3VideoModel(config).eval()
    _keep_objects(model.tracker_model)
    size = {"height": image_size, "width": image_size}
    processor = Sam3VideoProcessor(image_processor=Sam3ImageProcessor(size=size),
                                   video_processor=Sam2VideoVideoProcessor(size=size),
                                   tokenizer=clip_tokenizer(CLIPTokenizer, max_length=32))
    model.save_pretrained(out, safe_serialization=True)
    processor.save_pretrained(out)
    return out
