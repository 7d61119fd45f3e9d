"""Beat tracking: click tracks with known beats, tempo octave, downbeats, errors."""
from __future__ import annotations

import json

import numpy as np
import pytest

from dancekit.beat import (Beats, choose_tempo, estimate_downbeats, onset_envelope,
                           pulse_clarity, track_beats)
from dancekit.errors import ArgumentError, AudioError

SR = 22050


def click_track(bpm, seconds, accent_every=None, accent_phase=0, start=0.5, seed=0):
    """Decaying 1 kHz clicks at ``bpm``; accented clicks are louder and carry
    an 80 Hz thump. Returns (samples, click times in seconds)."""
    rng = np.random.default_rng(seed)
    y = np.zeros(int(seconds * SR), dtype=np.float64)
    t = np.arange(start, seconds - 0.1, 60.0 / bpm)
    n = int(0.03 * SR)
    s = np.arange(n) / SR
    click = np.sin(2 * np.pi * 1000 * s) * np.exp(-s / 0.005)
    thump = np.sin(2 * np.pi * 80 * s) * np.exp(-s / 0.01)
    for i, tt in enumerate(t):
        a = int(round(tt * SR))
        accented = accent_every is not None and i % accent_every == accent_phase
        y[a:a + n] += (0.9 if accented else 0.3) * click + (0.9 * thump if accented else 0.0)
    y += 1e-3 * rng.standard_normal(len(y))
    return y.astype(np.float32), t


@pytest.mark.parametrize("bpm", [90.0, 128.0])
def test_click_track_tempo_and_beat_times(bpm):
    y, clicks = click_track(bpm, 20.0, seed=int(bpm))
    beats = track_beats(y, SR, downbeats=False)
    assert isinstance(beats, Beats)
    # both tempos lie in the preferred 70-180 BPM range: no octave change
    assert beats.tempo_bpm == pytest.approx(bpm, rel=0.04)
    err = np.abs(beats.times[:, None] - clicks[None, :]).min(axis=1)
    assert err.max() < 0.020
    # nearly every click is found (trim may drop one at each end)
    assert len(beats.times) >= len(clicks) - 2
    assert np.all(np.diff(beats.times) > 0)
    assert beats.strength.shape == beats.times.shape
    assert beats.strength.max() == pytest.approx(1.0) and beats.strength.min() >= 0


def test_tempo_hint_picks_the_half_tempo_octave():
    y, clicks = click_track(120.0, 20.0)
    beats = track_beats(y, SR, tempo_hint_bpm=60.0, downbeats=False)
    assert beats.tempo_bpm == pytest.approx(60.0, rel=0.04)
    assert np.median(np.diff(beats.times)) == pytest.approx(1.0, rel=0.04)
    # every beat is still on a click
    assert np.abs(beats.times[:, None] - clicks[None, :]).min(axis=1).max() < 0.020


@pytest.mark.parametrize("meter,phase", [(3, 1), (4, 2), (2, 0)])
def test_accented_clicks_give_meter_and_downbeat_phase(meter, phase):
    y, clicks = click_track(110.0, 24.0, accent_every=meter, accent_phase=phase, seed=meter)
    beats = track_beats(y, SR)
    assert beats.beats_per_bar == meter
    accented = clicks[phase::meter]
    got = beats.downbeat_times
    assert len(got) >= len(accented) - 2
    # every reported downbeat is an accented click
    assert np.abs(got[:, None] - accented[None, :]).min(axis=1).max() < 0.020
    # accented beats are stronger than the others
    acc = np.isin(np.arange(len(beats.times)), beats.downbeats)
    assert beats.strength[acc].mean() > beats.strength[~acc].mean()


def test_even_clicks_give_no_downbeats():
    y, _ = click_track(100.0, 20.0)
    beats = track_beats(y, SR)
    assert beats.beats_per_bar is None and beats.downbeats.size == 0
    assert beats.info["downbeat_level"] is None


@pytest.mark.parametrize("meter,phase", [(3, 1), (2, 0)])
def test_a_known_four_beat_metre_keeps_a_bar_it_cannot_tell_apart(meter, phase):
    # a 3-beat bar is no 2-beat reading to refine; an even 2-beat click pattern gives no
    # harmony change to tell beat 1 from beat 3, so its 2-beat bar stands
    y, _ = click_track(110.0, 24.0, accent_every=meter, accent_phase=phase, seed=meter)
    plain, four = track_beats(y, SR), track_beats(y, SR, meter_prior=4)
    assert plain.beats_per_bar == four.beats_per_bar == meter
    assert np.array_equal(plain.downbeats, four.downbeats) and four.info["downbeat_level"] == "dance"
    with pytest.raises(ArgumentError, match="meter_prior"):
        track_beats(y, SR, meter_prior=5)


def test_estimate_downbeats_needs_confidence():
    rng = np.random.default_rng(3)
    cues = rng.standard_normal((3, 60))
    assert estimate_downbeats(cues)[0] is None
    cues[:, 1::3] += 3.0
    m, p, t = estimate_downbeats(cues)
    assert (m, p) == (3, 1) and t > 3.0


@pytest.mark.parametrize("kind", ["noise", "silence"])
def test_no_pulse_raises_audio_error_with_file_name(kind):
    rng = np.random.default_rng(7)
    y = 0.1 * rng.standard_normal(SR * 30) if kind == "noise" else np.zeros(SR * 5)
    msg = r"no beats found in song\.wav; give music with a steady pulse"
    with pytest.raises(AudioError, match=msg):
        track_beats(y.astype(np.float32), SR, name="song.wav")


def test_pulse_clarity_separates_noise_from_clicks():
    rng = np.random.default_rng(11)
    noise = (0.1 * rng.standard_normal(SR * 40)).astype(np.float32)
    clicks, _ = click_track(100.0, 40.0)
    cn = pulse_clarity(*onset_envelope(noise, SR))
    cc = pulse_clarity(*onset_envelope(clicks, SR))
    assert cn < 5.5 < cc and cc > 10 * cn


def _pulse_env(period_s, seconds=60.0, rate=SR / 512, accent_every=None):
    t = np.arange(int(seconds * rate)) / rate
    env = np.zeros_like(t)
    beats = np.arange(0.3, seconds - 0.1, period_s)
    idx = np.round(beats * rate).astype(int)
    env[idx] = 1.0
    if accent_every:
        env[idx[::accent_every]] = 2.0
    return env, rate


def test_choose_tempo_corrects_octave_errors_without_motion():
    env, rate = _pulse_env(0.5)  # 120 BPM
    for wrong in (240.0, 60.0):
        tempo, cands, scores = choose_tempo(env, rate, wrong)
        assert tempo == pytest.approx(120.0)
        assert len(cands) == len(scores)
    # in range: librosa's estimate is kept
    assert choose_tempo(env, rate, 120.0)[0] == pytest.approx(120.0)


def test_choose_tempo_follows_the_motion_period():
    # waltz-like: 88 BPM beats, accent per bar of 3; librosa doubled it to 176
    env, rate = _pulse_env(60 / 88, accent_every=3)
    assert choose_tempo(env, rate, 176.0)[0] == pytest.approx(176.0)  # no motion: in range
    bar = 3 * 60 / 88
    assert choose_tempo(env, rate, 176.0, prefer_periods_seconds=[bar])[0] == pytest.approx(88.0)
    # a motion period that matches no candidate is ignored
    odd = choose_tempo(env, rate, 176.0, prefer_periods_seconds=[1.23 * bar])[0]
    assert odd == pytest.approx(176.0)


def test_real_waltz_octave_and_meter_from_motion():
    """DANCE_W_25: librosa's estimate is ~172 BPM; the dancer's bar period
    (motion repeats per bar of 3 beats) brings it to a slow waltz."""
    from tests.datapaths import data_dir

    from dancekit.audio import load_audio
    from dancekit.sync import motion_periods

    take = data_dir("tang2018", "DANCE_W_25")
    sk = json.loads((take / "skeletons.json").read_text())
    pos = (np.asarray(sk["skeletons"]) + np.asarray(sk["center"])[:, None]) / 100.0
    audio = load_audio(take / "audio.mp3")
    periods = motion_periods(pos, 25.0)
    beats = track_beats(audio.samples, audio.sample_rate, prefer_periods_seconds=periods,
                        name="audio.mp3")
    assert 75.0 <= beats.tempo_bpm <= 95.0
    assert beats.info["librosa_tempo_bpm"] > 150.0
    assert beats.beats_per_bar == 3
    # beat spacing agrees with the tempo
    assert 60.0 / np.median(np.diff(beats.times)) == pytest.approx(beats.tempo_bpm, rel=0.05)


def test_half_tempo_dance_beats_are_the_accented_music_beats():
    # 4/4 at 120 BPM, bar accent on beat index 1: at half tempo the dance takes
    # every other music beat, the parity that holds the downbeats
    y, clicks = click_track(120.0, 30.0, accent_every=4, accent_phase=1, seed=5)
    beats = track_beats(y, SR, tempo_hint_bpm=60.0)
    assert beats.info["level"] == 0.5
    assert beats.tempo_bpm == pytest.approx(60.0, rel=0.03)
    err = np.abs(beats.times[:, None] - clicks[None, :]).min(axis=1)
    assert err.max() < 0.020
    accented = clicks[1::4]
    on_accent = np.abs(beats.times[:, None] - accented[None, :]).min(axis=1) < 0.02
    assert on_accent[::2].all() or on_accent[1::2].all()  # every other dance beat is a bar start
    # the dance-level bar is 2 dance beats (one 4/4 bar), starting on the accents
    assert beats.beats_per_bar == 2
    assert np.abs(beats.downbeat_times[:, None] - accented[None, :]).min(axis=1).max() < 0.02


def test_estimate_downbeats_on_chosen_meters_only():
    rng = np.random.default_rng(2)
    cues = rng.normal(0.0, 0.3, (3, 64))
    cues[:, 1::4] += 2.0  # a 4-beat bar, downbeat at index 1: at m = 2 it reads just as well
    assert estimate_downbeats(cues)[:2] == (4, 1)
    assert estimate_downbeats(cues, meters=(2,))[:2] == (2, 1)
    assert estimate_downbeats(cues, meters=(3,))[0] is None  # no 3-beat pattern there


def test_half_level_reads_the_bar_from_the_music_beats_where_the_dance_beats_show_none():
    # subsea (152 BPM, 4/4) danced at half tempo: the dance beats (every other music beat)
    # cannot tell beat 1 from beat 3, the music's own beats can
    from dancekit.audio import load_audio
    from tests.datapaths import data_dir

    audio = load_audio(data_dir("music", "supertuxkart-data", "subsea.ogg"))
    half = track_beats(audio.samples, audio.sample_rate, tempo_hint_bpm=86.1)
    full = track_beats(audio.samples, audio.sample_rate)
    assert half.info["level"] == 0.5 and full.info["level"] == 1.0
    assert half.info["downbeat_level"] == "music"
    assert half.beats_per_bar == 2 and half.info["downbeat_t"] >= 2.5
    # the dance's downbeats lie on the full-tempo analysis' downbeats
    d = np.abs(half.downbeat_times[:, None] - full.downbeat_times[None, :]).min(axis=1)
    assert len(half.downbeat_times) > 100 and np.mean(d < 0.03) > 0.95


def test_double_tempo_adds_the_off_beats():
    y, clicks = click_track(75.0, 30.0, seed=9)
    off, _ = click_track(75.0, 30.0, start=0.5 + 0.4, seed=10)
    y = (y + 0.4 * off).astype(np.float32)
    beats = track_beats(y, SR, tempo_hint_bpm=150.0, downbeats=False)
    assert beats.tempo_bpm == pytest.approx(150.0, rel=0.03)
    every = np.sort(np.concatenate([clicks, clicks + 0.4]))
    err = np.abs(beats.times[:, None] - every[None, :]).min(axis=1)
    assert np.median(err) < 0.02 and (err < 0.05).mean() > 0.95


def test_half_level_prefers_a_two_beat_bar():
    rng = np.random.default_rng(4)
    cues = rng.standard_normal((3, 80))
    cues[:, 0::4] += 2.0  # a 4/4 bar: strong first beat, a weaker accent on the third,
    cues[:, 2::4] += 1.2  # so a 2-beat grouping scores best by t alone
    assert estimate_downbeats(cues)[:2] == (4, 0)  # at the music's own level: 4/4 over 2/4
    # the same cues as beats at half the music's tempo: 4 of them are two bars
    assert estimate_downbeats(cues, half_level=True)[:2] == (2, 0)


def test_grid_fills_the_song_in_whole_bars():
    from dancekit.synth import _extend_grid

    times = np.arange(5.0, 20.0, 0.5)
    down = np.arange(1, len(times), 3)
    grid, gdown, front = _extend_grid(times, down, 3, 23.2)
    assert front % 3 == 0 and grid[0] < 1.5 + 1e-9 and grid[0] >= 0
    assert 23.2 - grid[-1] < 0.5
    np.testing.assert_allclose(np.diff(grid), 0.5)
    np.testing.assert_allclose(grid[front:front + len(times)], times)
    # the bar phase runs on through the filled beats
    assert np.all(np.diff(gdown) == 3) and grid[gdown[0]] < 1.5 + 1e-9
    assert set(down + front) <= set(gdown)


def _librosa_frames(env, bpm, tightness):
    import librosa

    _, ref = librosa.beat.beat_track(onset_envelope=env, sr=SR, hop_length=512, bpm=bpm,
                                     tightness=tightness, trim=False, units="frames")
    return np.asarray(ref)


@pytest.mark.parametrize("bpm,track_bpm", [(90.0, 90.0), (128.0, 64.0), (128.0, 133.0), (75.0, 176.0)])
def test_ellis_beats_match_librosa_on_click_tracks(bpm, track_bpm):
    """dancekit's own Ellis tracker (synth does not import librosa.beat) gives
    librosa's frames, including at a tempo the clicks do not have."""
    from dancekit.beat import ellis_beats

    y, _ = click_track(bpm, 20.0, accent_every=3, seed=int(bpm))
    env, rate = onset_envelope(y, SR, aggregate="median")
    for tightness in (100.0, 400.0):
        ours = ellis_beats(env, rate, track_bpm, tightness)
        assert len(ours) > 5
        np.testing.assert_array_equal(ours, _librosa_frames(env, track_bpm, tightness))


def test_ellis_beats_match_librosa_on_real_music():
    from tests.datapaths import data_dir

    from dancekit.audio import load_audio
    from dancekit.beat import ellis_beats

    audio = load_audio(data_dir("music", "supertuxkart-data", "hacienda.ogg"), sample_rate=SR)
    env, rate = onset_envelope(audio.samples, SR, aggregate="median")
    for bpm in (64.6, 129.2, 151.0):
        np.testing.assert_array_equal(ellis_beats(env, rate, bpm), _librosa_frames(env, bpm, 100.0))


def test_ellis_beats_edge_cases():
    from dancekit.beat import ellis_beats

    assert len(ellis_beats(np.zeros(500), 43.07, 120.0)) == 0
    short = np.zeros(10)
    short[3] = 1.0
    assert ellis_beats(short, 43.07, 120.0).tolist() == _librosa_frames(short, 120.0, 100.0).tolist()
    with pytest.raises(AudioError, match="too fast"):
        ellis_beats(np.ones(100), 43.07, 1e6)


def test_backbeat_phase_puts_the_downbeat_on_the_kick_and_the_harmony_change_not_the_snare():
    from dancekit.beat import backbeat_phase

    rng = np.random.default_rng(11)
    cues = rng.normal(0.0, 0.3, (3, 96))  # onset, low band, chroma change at 96 music beats
    cues[0, 3::4] += 3.0  # a loud snare on one backbeat (beat 3 of a bar starting at index 1)
    cues[1, 1::4] += 0.8  # the kick and the harmony change on the downbeat
    cues[2, 1::4] += 0.8
    phase, t = backbeat_phase(cues)
    assert phase == 1 and t > 2
    # read as plain accents, the loud snare takes the bar
    assert estimate_downbeats(cues, meters=(4,))[1] == 3


#: kart_grand_prix (136 BPM, 4/4): madmom 0.16.1's DBN downbeat tracker (run outside this
#: project; it needs numpy < 1.24), whose beats and ours agree within 70 ms on the whole
#: song; its beats 1 to 4 of six bars, seconds.
KART_BEATS = {1: np.array([1.34, 19.11, 36.89, 54.67, 72.45, 90.23]),
              2: np.array([1.78, 19.56, 37.34, 55.11, 72.89, 90.67]),
              3: np.array([0.45, 18.22, 36.0, 53.78, 71.56, 89.34]),
              4: np.array([0.89, 18.67, 36.45, 54.23, 72.0, 89.78])}


def _hit(times, ref):
    """Each reference beat has one of ``times`` within 70 ms."""
    return np.abs(np.asarray(times)[None, :] - ref[:, None]).min(axis=1) < 0.07


def _kart():
    from dancekit.audio import load_audio
    from tests.datapaths import data_dir

    return load_audio(data_dir("music", "supertuxkart-data", "kart_grand_prix.ogg"))


def test_half_level_dances_on_the_downbeat_and_third_beat_not_the_backbeat():
    audio = _kart()
    half = track_beats(audio.samples, audio.sample_rate, tempo_hint_bpm=68.0)
    assert half.info["level"] == 0.5 and half.beats_per_bar == 2
    assert _hit(half.times, KART_BEATS[1]).all() and _hit(half.times, KART_BEATS[3]).all()
    assert not _hit(half.times, KART_BEATS[2]).any() and not _hit(half.times, KART_BEATS[4]).any()
    assert _hit(half.downbeat_times, KART_BEATS[1]).all() and not _hit(half.downbeat_times, KART_BEATS[3]).any()


def test_a_bar_the_beats_do_not_show_is_read_from_every_other_beat():
    # at its own tempo no metre stands out on kart_grand_prix's beats (t 1.0); every other
    # beat, at the downbeat's parity, shows a clear 2-beat bar: the 4/4 bar
    audio = _kart()
    full = track_beats(audio.samples, audio.sample_rate)
    assert full.info["level"] == 1.0 and full.beats_per_bar == 4 and full.info["downbeat_level"] == "pairs"
    assert _hit(full.downbeat_times, KART_BEATS[1]).all()
    for k in (2, 3, 4):
        assert not _hit(full.downbeat_times, KART_BEATS[k]).any()


#: madmom's downbeats of subsea.ogg between 30 and 50 s (DBNDownBeatTracker, 4/4, the same trial
#: as KART_BEATS); its beat 3 lies halfway between them.
SUBSEA_DOWNBEATS = np.array([30.4, 32.0, 33.6, 35.2, 36.8, 38.4, 40.0, 41.6, 43.2, 44.8, 46.4, 48.0, 49.6])


def test_a_known_four_beat_metre_turns_a_two_beat_reading_into_the_musics_bar():
    # subsea's beats show a clear 2-beat bar (t 4.4), so every other "downbeat" is madmom's
    # beat 3; with the pack's 4 beats per bar, the 4-beat bar on the more accented of the
    # two lands on madmom's downbeats
    from dancekit.audio import load_audio
    from tests.datapaths import data_dir

    audio = load_audio(data_dir("music", "supertuxkart-data", "subsea.ogg"))
    plain = track_beats(audio.samples, audio.sample_rate)
    assert plain.beats_per_bar == 2
    four = track_beats(audio.samples, audio.sample_rate, meter_prior=4)
    assert four.beats_per_bar == 4 and four.info["downbeat_level"] == "prior"
    assert np.array_equal(four.times, plain.times)
    inside = (four.downbeat_times > 30.0) & (four.downbeat_times < 50.0)
    assert inside.sum() == len(SUBSEA_DOWNBEATS)
    assert _hit(four.downbeat_times[inside], SUBSEA_DOWNBEATS).all()
    halves = SUBSEA_DOWNBEATS[:-1] + np.diff(SUBSEA_DOWNBEATS) / 2
    assert not _hit(four.downbeat_times, halves).any()
    assert set(four.downbeats) <= set(plain.downbeats)
    assert four.info["downbeat_t"] >= 2.5  # the harmony changes on madmom's beat 1, not beat 3


def test_half_level_keeps_the_dance_beats_own_four_beat_bar_where_the_music_was_tracked_in_eighths():
    # DANCE_R_5: the tracker follows its music at 161.5 BPM, madmom (see KART_BEATS) at 80 BPM
    # in 4/4. At the dance's 80.7 BPM the dance beats are the real beats and show a 4-beat bar
    # of their own, which must stand (read as 2 dance beats, the rumba takes' bars broke)
    from dancekit.audio import load_audio
    from tests.datapaths import data_dir

    audio = load_audio(data_dir("tang2018", "DANCE_R_5", "audio.mp3"))
    half = track_beats(audio.samples, audio.sample_rate, tempo_hint_bpm=80.7)
    assert half.info["level"] == 0.5 and half.info["music_tempo_bpm"] > 150
    assert half.beats_per_bar == 4 and half.info["downbeat_level"] == "dance"


def _tempo_change_song(a_bpm, b_bpm, seconds=45.0, extra_beats=0, downbeats=False):
    """Two starter songs joined on a bar line (or ``extra_beats`` after it): (samples, true
    beat times (s), the join (s)), and with ``downbeats`` the true downbeat times (s) too."""
    from dancekit.starter.music import make_song, section_bars

    secs = ["verse", "chorus", "verse"]
    a = make_song(float(a_bpm), secs, 3, SR, section_bars(seconds, a_bpm, secs))
    b = make_song(float(b_bpm), secs, 4, SR, section_bars(seconds, b_bpm, secs))
    bars = len(a.beat_times) // 4 - (1 if extra_beats else 0)
    join = a.beat_times[0] + (bars * 4 + extra_beats) * 60.0 / a_bpm
    cut = int(round(join * SR))
    y = np.concatenate([np.asarray(a.samples[:cut], np.float32), np.asarray(b.samples, np.float32)])
    at = np.asarray(a.beat_times)
    true = np.concatenate([at[at < join - 1e-6], np.asarray(b.beat_times) + cut / SR])
    if downbeats:  # the starter songs' bars start on their first beat
        down = np.concatenate([at[::4][at[::4] < join - 1e-6], np.asarray(b.beat_times)[::4] + cut / SR])
        return y, true, cut / SR, down
    return y, true, cut / SR


@pytest.mark.parametrize("a_bpm,b_bpm", [(128, 96), (96, 128), (120, 150), (120, 80)])
def test_a_song_that_changes_tempo_is_tracked_span_by_span(a_bpm, b_bpm):
    """The beats follow the tempo change (one tempo for the whole song put every other
    step of one part between its beats), each part at its own beat (120 -> 80 was tracked
    at 60 then 81 when a span took the octave nearest the song's tempo), with no beat lost
    where the two meet; the map says where it changes, and the bar runs on across a change
    on a bar line."""
    y, true, join = _tempo_change_song(a_bpm, b_bpm)
    b = track_beats(y, SR)
    spans = b.info["tempo_map"]
    assert spans is not None and len(spans) == 2
    assert abs(spans[1]["start_s"] - join) < 2.0
    for span, bpm in zip(spans, (a_bpm, b_bpm)):
        assert abs(np.log(span["bpm"] / bpm)) < 0.03
    near = np.min(np.abs(b.times[:, None] - true[None, :]), axis=1)
    for part in (b.times < join, b.times >= join):
        assert (near[part] < 0.07).mean() >= 0.95
    hit = np.min(np.abs(true[:, None] - b.times[None, :]), axis=1) < 0.07
    for part in (true < join, true >= join):  # every beat of each part, not every other one
        assert hit[part].mean() >= 0.95
    gaps = np.diff(b.times)
    assert gaps.max() < 1.5 * 60.0 / min(a_bpm, b_bpm)  # no beat lost at the change
    assert b.beats_per_bar == 4


def test_a_steady_song_has_no_tempo_map_and_one_tempo_can_be_asked_for():
    """No tempo map where the tempo holds (even over a long song at one tempo), the
    same beats as one tempo asked for; asked for, one tempo also on a song that changes."""
    y, _ = click_track(100.0, 90.0, accent_every=4)
    assert track_beats(y, SR).info["tempo_map"] is None
    y, true, join = _tempo_change_song(128, 96)
    one = track_beats(y, SR, tempo_changes=False)
    assert one.info["tempo_map"] is None
    near = np.min(np.abs(one.times[:, None] - true[None, :]), axis=1)
    assert (near[one.times >= join] < 0.07).mean() < 0.5  # one tempo: every other step off the beat


def test_a_change_off_the_bar_line_moves_the_bar_and_keeps_the_metre():
    """Joined two beats into a bar, the bar moves at the change: read span by span, both
    parts keep their 4/4 and their own downbeats (read whole, the song showed no metre)."""
    y, true, join, down = _tempo_change_song(128, 96, extra_beats=2, downbeats=True)
    b = track_beats(y, SR)
    assert b.info["tempo_map"] is not None and b.beats_per_bar == 4
    got = b.times[b.downbeats]
    for part in (down < join - 4.0, down > join + 4.0):
        near = np.min(np.abs(down[part][:, None] - got[None, :]), axis=1) < 0.07
        assert near.mean() >= 0.8
